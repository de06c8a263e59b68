//! Real glTF models through the whole pipeline on the GPU (textures, materials, validation-clean).

use arlight_tests::{shared_data, with_gpu};
use renderer::convolve::IblDesc;
use renderer::envmap::Equirect;
use renderer::forward::OutputFormat;
use renderer::model::load_model;
use renderer::render::{self, FrameSettings};

#[test]
fn textured_models_render_validation_clean() {
    let eq = Equirect::from_fn(128, 64, "sky gradient", |d| {
        let t = (0.5 + 0.5 * d.y) as f32;
        [0.2 + 0.8 * t, 0.3 + 0.6 * t, 0.4 + 0.5 * t]
    });
    for file in [
        "Duck_threejs_reexport.glb",
        "WaterBottle_blender_reexport.glb",
        "pmndrs_suzi.glb",
    ] {
        let model = load_model(&shared_data().join("models").join(file)).unwrap();
        let frame = with_gpu(|ctx| {
            let (lighting, _) = render::prepare_lighting(
                ctx,
                &eq,
                Some(32),
                IblDesc {
                    specular_size: 32,
                    ..Default::default()
                },
            )?;
            let settings = FrameSettings {
                width: 96,
                height: 72,
                format: OutputFormat::LinearHdr,
                ..Default::default()
            };
            let r = render::render_frame(ctx, &lighting, &model, &settings);
            renderer::gpu::destroy(ctx, lighting);
            r
        })
        .0;
        assert!(
            frame.linear.iter().all(|p| p.iter().all(|v| v.is_finite())),
            "{file}: non-finite pixel"
        );
        // The object covers the frame's centre and is not the background there.
        let centre = frame.linear[(36 * 96 + 48) as usize];
        let corner = frame.linear[0];
        println!(
            "{file}: centre {centre:?}, corner {corner:?}, {} textures",
            model.textures.len()
        );
        assert!(centre != corner, "{file}: nothing drawn at the centre");
    }
}
