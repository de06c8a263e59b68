//! Colour conventions shared by the runtime and its float64 references: the sRGB transfer
//! curves and Rec. 709 luminance.

use glam::DVec3;

/// Rec. 709 luminance weights (the sRGB primaries' Y row).
pub const LUMINANCE: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// Rec. 709 relative luminance of linear RGB.
pub fn luminance(rgb: DVec3) -> f64 {
    rgb.dot(DVec3::from(LUMINANCE))
}

/// Linear → sRGB-encoded, IEC 61966-2-1 piecewise curve (no clamping).
pub fn srgb_encode(linear: f64) -> f64 {
    if linear <= 0.0031308 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB-encoded → linear, IEC 61966-2-1 piecewise curve (no clamping).
pub fn srgb_decode(encoded: f64) -> f64 {
    if encoded <= 0.04045 {
        encoded / 12.92
    } else {
        ((encoded + 0.055) / 1.055).powf(2.4)
    }
}
