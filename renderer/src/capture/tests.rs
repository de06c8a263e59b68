use super::*;
use glam::{DQuat, DVec2, DVec3};

fn yuv(w: u32, h: u32, ys: u32, cs: u32, cp: u32) -> FrameDesc {
    FrameDesc {
        width: w,
        height: h,
        layout: PixelLayout::Yuv420 {
            y: PlaneLayout {
                row_stride: ys,
                pixel_stride: 1,
            },
            u: PlaneLayout {
                row_stride: cs,
                pixel_stride: cp,
            },
            v: PlaneLayout {
                row_stride: cs,
                pixel_stride: cp,
            },
            range: YuvRange::Full,
        },
    }
}

#[test]
fn plane_lengths_and_layout_names() {
    // 5x3 NV21 with 8-byte rows: chroma 3x2, interleaved.
    let d = yuv(5, 3, 8, 8, 2);
    assert_eq!(
        d.required_plane_lengths(),
        vec![2 * 8 + 5, 8 + 2 * 2 + 1, 8 + 5]
    );
    let y = vec![0u8; 21];
    let vu = [0u8; 14];
    let planes: [&[u8]; 3] = [&y, &vu[1..], &vu[..13]];
    assert_eq!(d.yuv_name(&planes), "NV21");
    d.validate("nv21", &planes).unwrap();
    let planes: [&[u8]; 3] = [&y, &vu[..13], &vu[1..]];
    assert_eq!(d.yuv_name(&planes), "NV12");
    let i420 = yuv(5, 3, 5, 3, 1);
    let buf = [0u8; 15 + 6 + 6];
    let planes: [&[u8]; 3] = [&buf[..15], &buf[15..21], &buf[21..]];
    assert_eq!(i420.yuv_name(&planes), "I420");
    i420.validate("i420", &planes).unwrap();
}

#[test]
fn bad_frames_are_named() {
    let d = yuv(6, 4, 6, 3, 1);
    let y = vec![0u8; 24];
    let c = vec![0u8; 6];
    let short = vec![0u8; 5];
    let e = d.validate("frame 3", &[&y, &c, &short]).unwrap_err();
    assert!(e.to_string().contains("frame 3") && e.to_string().contains("plane V"));
    let e = d.validate("frame 3", &[&y, &c]).unwrap_err();
    assert!(e.to_string().contains("3 plane(s), 2 were given"), "{e}");
    let narrow = yuv(6, 4, 5, 3, 1);
    let e = narrow.validate("f", &[&y, &c, &c]).unwrap_err();
    assert!(e.to_string().contains("row stride 5"), "{e}");
    let e = FrameDesc::rgba8(0, 4).validate("f", &[&y]).unwrap_err();
    assert!(e.to_string().contains("0x4"), "{e}");
}

#[test]
fn panotools_orientation_known_answers() {
    let fwd = |q: DQuat| q * DVec3::Z;
    let near = |a: DVec3, b: DVec3| (a - b).length() < 1e-12;
    assert!(near(fwd(world_from_panotools(0.0, 0.0, 0.0)), DVec3::NEG_Z));
    // Yaw 90: looking right (+X); pitch 90: looking up.
    assert!(near(fwd(world_from_panotools(90.0, 0.0, 0.0)), DVec3::X));
    assert!(near(fwd(world_from_panotools(0.0, 90.0, 0.0)), DVec3::Y));
    // Camera down (+y) is world down at zero angles.
    assert!(near(
        world_from_panotools(0.0, 0.0, 0.0) * DVec3::Y,
        DVec3::NEG_Y
    ));
}

#[test]
fn projection_centre_and_distortion() {
    let cam = FrameCamera {
        width: 640,
        height: 480,
        intrinsics: Intrinsics::from_hfov(640, 480, 90.0, DVec2::ZERO),
        distortion: PanoToolsRadial {
            a: 0.0,
            b: -0.01,
            c: 0.0,
        },
        world_from_camera: world_from_panotools(0.0, 0.0, 0.0),
        exposure: Exposure::REFERENCE,
        response: Response::Srgb,
        white_balance: [1.0; 3],
        vignetting: Vignetting::NONE,
    };
    let p = cam.project(DVec3::NEG_Z).unwrap();
    assert!((p - DVec2::new(320.0, 240.0)).length() < 1e-9);
    assert!(cam.project(DVec3::Z).is_none());
    // 45 degrees right: ideal x = fx = 320 from the centre, r = 320/240; distorted by scale(r).
    let p = cam.project(DVec3::new(1.0, 0.0, -1.0)).unwrap();
    let r = 320.0 / 240.0;
    let s = -0.01 * r * r + 1.01;
    assert!((p.x - (320.0 + 320.0 * s)).abs() < 1e-9, "{p}");
}

#[test]
fn a_frame_touches_only_the_faces_it_sees() {
    // A 640×480 phone over 65°, as the virtual phone's default.
    let camera_at = |pose: DQuat| FrameCamera {
        width: 640,
        height: 480,
        intrinsics: Intrinsics::from_hfov(640, 480, 65.0, DVec2::ZERO),
        distortion: PanoToolsRadial::default(),
        world_from_camera: pose,
        exposure: Exposure::REFERENCE,
        response: Response::Srgb,
        white_balance: [1.0; 3],
        vignetting: Vignetting::NONE,
    };
    // Looking at the horizon towards -Z: +Z (behind) is never touched.
    let cam = camera_at(world_from_panotools(0.0, 0.0, 0.0));
    let rects = face_rects(&cam, 64);
    let faces: Vec<u32> = rects.iter().map(|r| r.face).collect();
    assert!(!faces.contains(&4), "{faces:?}");
    assert!(faces.contains(&5));
    let texels: u64 = rects.iter().map(|r| r.texels()).sum();
    println!(
        "65° frame at the horizon: rects {rects:?}, {texels} of {} texels",
        6 * 64 * 64
    );
    assert!(texels < 2 * 64 * 64);
    // Pitched and rolled poses, at sizes below, at and off the rectangle grid's:
    // every texel the frame sees lies in exactly one rectangle (the bands of a face do not overlap,
    // or the projection would blend a texel twice).
    let mut seen = 0usize;
    let mut in_rects = 0u64;
    let poses = [
        (0.0, 0.0, 0.0),
        (-150.0, 35.0, 0.0),
        (-20.0, -35.0, 30.0),
        (45.0, 70.0, -20.0),
        (120.0, -70.0, 0.0),
        (80.0, 90.0, 0.0),
        (10.0, -90.0, 45.0),
        (-95.0, 10.0, 90.0),
    ];
    for (k, &(yaw, pitch, roll)) in poses.iter().enumerate() {
        let cam = camera_at(world_from_panotools(yaw, pitch, roll));
        for n in [16u32, 64, 100] {
            let rects = face_rects(&cam, n);
            in_rects += rects.iter().map(|r| r.texels()).sum::<u64>();
            for face in 0..6u32 {
                for j in 0..n {
                    for i in 0..n {
                        let holding = rects
                            .iter()
                            .filter(|r| {
                                r.face == face
                                    && (r.x0..r.x1).contains(&i)
                                    && (r.y0..r.y1).contains(&j)
                            })
                            .count();
                        assert!(
                            holding <= 1,
                            "pose {k}, {n}²: texel {face} ({i}, {j}) twice"
                        );
                        let dir = crate::directions::cube_texel_dir(
                            face as usize,
                            n as usize,
                            i as usize,
                            j as usize,
                        );
                        if cam.sees(dir) {
                            seen += 1;
                            assert_eq!(holding, 1, "pose {k}, {n}²: texel {face} ({i}, {j})");
                        }
                    }
                }
            }
        }
    }
    println!("8 poses: {in_rects} texels in the rectangles for {seen} seen");
}
