//! SH9 on the GPU (sh_project.comp: parallel reduction, convolution, evaluation into the
//! irradiance cube) against the float64 projection of the same cube level (renderer::sh).

use arlight_tests::{shared_data, with_gpu};
use renderer::convolve::{Diffuse, IblDesc};
use renderer::envmap::load_equirect;
use renderer::{environment, render, sh};

#[test]
fn gpu_sh9_matches_the_float64_projection() {
    for (file, hanning) in [("courtyard.hdr", 0.0f32), ("sunrise.hdr", 3.0)] {
        let eq = load_equirect(&shared_data().join("env").join(file)).unwrap();
        let desc = IblDesc {
            diffuse: Diffuse::Sh9 { hanning },
            specular_size: 8,
            ..Default::default()
        };
        let (gpu, level) = with_gpu(|ctx| {
            let (lighting, _) = render::prepare_lighting(ctx, &eq, None, desc)?;
            let coeffs = lighting.ibl.sh9_coefficients();
            let level = environment::read_cube_level(
                ctx,
                &lighting.env.cube,
                lighting.ibl.irradiance_source_level,
            );
            let n = lighting.env.size >> lighting.ibl.irradiance_source_level;
            renderer::gpu::destroy(ctx, lighting);
            Ok((coeffs?.expect("SH9 coefficients"), (level?, n as usize)))
        });
        let window = if hanning > 0.0 {
            sh::Window::Hanning(hanning as f64)
        } else {
            sh::Window::None
        };
        let cpu = sh::sh9_to_gpu(&sh::project_cube(&level.0, level.1), window);
        let scale = cpu[0][..3].iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let mut worst = 0.0f32;
        for (g, c) in gpu.iter().zip(&cpu) {
            for k in 0..3 {
                worst = worst.max((g[k] - c[k]).abs() / scale);
            }
        }
        println!("{file}: GPU SH9 vs float64 projection of the same level: max |Δc| = {worst:.2e} of |L00|");
        // f32 accumulation over 6 x 64² texels in a fixed reduction order.
        assert!(worst < 1e-5, "{file}: {worst}");
    }
}
