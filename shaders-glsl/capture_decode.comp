#version 450
#extension GL_GOOGLE_include_directive : require
// The capture's decode for a camera with an analytic response and no vignetting (capture.rs picks
// it or capture_decode_photometric.comp per frame): capture_decode.glsl.
#include "capture_decode.glsl"
