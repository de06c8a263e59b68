//! `arlight capture` as a user runs it on real photos: the durlach project against the author's
//! stitch, with and without its photometric model, and the inputs it refuses by name.

mod common;
use common::*;

/// `arlight capture` of the durlach photos at 32² faces against the author's stitch with the poses
/// `poses` (and `extra` arguments): its stdout.
fn durlach_capture(out: &std::path::Path, poses: &str, extra: &[std::ffi::OsString]) -> String {
    let dir = shared("camera/durlach");
    run_clean(
        arlight()
            .args(["capture", "--size", "32", "--frames"])
            .arg(&dir)
            .arg("--poses")
            .arg(dir.join(poses))
            .arg("--reference")
            .arg(dir.join("stitched_equirect_2048x1024.jpg"))
            .args(extra)
            .arg("--out")
            .arg(out)
            .arg("--json")
            .arg(out.with_extension("json")),
        "arlight capture failed",
    )
}

#[test]
fn durlach_photos_reconstruct_the_authors_stitch() {
    let dir = shared("camera/durlach");
    let out = std::env::temp_dir().join(format!("arlight-durlach-{}.exr", std::process::id()));
    // The stitch is decoded through the response nona encoded it with (its project's image 0).
    let a: Vec<std::ffi::OsString> = vec![
        "--reference-pto".into(),
        dir.join("hugin_A_commit7cbe306_roll180.pto").into(),
    ];
    // The CSV carries the poses and exposures alone: the sRGB response stands in and the
    // vignetting stays in the frames.
    let plain = durlach_capture(&out, "poses_from_hugin.csv", &a);
    // The .pto the CSV came from adds the EMoR response and the vignetting Hugin solved.
    let stdout = durlach_capture(&out, "hugin_B_commitf1242cf_upright.pto", &a);
    let coverage = number_after(&stdout, "coverage");
    let rms = number_after(&stdout, "luminance relative RMS");
    let codes = number_after(&stdout, "mean |Δ|");
    let yaw = number_after(&stdout, "fitted at yaw");
    let (plain_rms, plain_codes) = (
        number_after(&plain, "luminance relative RMS"),
        number_after(&plain, "mean |Δ|"),
    );
    println!(
        "coverage {coverage}%, luminance rel RMS {rms} (sRGB, no vignetting: {plain_rms}), mean \
         |Δ| {codes} codes ({plain_codes}), yaw {yaw}"
    );
    // Measured at 32² faces: coverage 86%, RMS 0.074 and 5.4 codes against 0.089 and 9.1 with
    // sRGB and no vignetting (the stitch compared with itself at 32²: 0.045, the resampling); the
    // stitch's yaw origin is 28° from solution B's, its horizon about 0.5° off, its canvas about
    // 1.012 x 360° by 1.008 x 180°.
    assert!(coverage > 80.0, "{coverage}");
    assert!(rms < 0.09 && codes < 7.0, "{rms} {codes}");
    assert!(
        rms < plain_rms - 0.01 && codes < plain_codes - 3.0,
        "the photometric model: {rms} {codes}, without: {plain_rms} {plain_codes}"
    );
    assert!((yaw + 28.0).abs() < 2.0, "{yaw}");
    // Hugin's photometric optimiser moved 10 of the 25 exposures more than 1/3 EV from the EXIF
    // (P1060380.JPG most: EXIF 13.41 EV, Eev 12.15): said once, the poses' exposure used.
    assert_eq!(
        stdout.matches("exposure: the EXIF of").count(),
        1,
        "{stdout}"
    );
    assert!(
        stdout.contains("the EXIF of 10 of 25 frames differs by more than 1/3 EV from the Eev")
            && stdout.contains("most P1060380.JPG: EXIF EV 13.41, Eev 12.15"),
        "{stdout}"
    );
    // The JSON holds the printed numbers (printed rounded).
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
            .unwrap();
    assert!(
        (json["coverage"].as_f64().unwrap() * 100.0 - coverage).abs() < 0.06,
        "{json}"
    );
    assert!(
        (json["lum_rel_rms"].as_f64().unwrap() - rms).abs() < 6e-4,
        "{json}"
    );
    assert!(
        (json["yaw_deg"].as_f64().unwrap() - yaw).abs() < 0.06,
        "{json}"
    );
    assert!(
        (json["mean_abs_srgb"].as_f64().unwrap() - codes).abs() < 0.06,
        "{json}"
    );
    assert_eq!(json["frames"], 25);
    assert_eq!(json["faces"], 32);
    let cross = image::open(out.with_extension("png")).unwrap();
    assert_eq!((cross.width(), cross.height()), (128, 96));
    for p in [
        out.clone(),
        out.with_extension("json"),
        out.with_extension("png"),
        out.with_extension("vs_reference.png"),
    ] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn capture_names_a_missing_frame() {
    let dir = std::env::temp_dir().join(format!("arlight-empty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let poses = shared("camera/durlach/poses_from_hugin.csv");
    expect_user_error(
        &[
            "capture".as_ref(),
            "--frames".as_ref(),
            dir.as_os_str(),
            "--poses".as_ref(),
            poses.as_os_str(),
            "--out".as_ref(),
            dir.join("x.exr").as_os_str(),
        ],
        "P1060369.JPG",
    );
}

#[test]
fn capture_refuses_a_falling_response_by_image() {
    // The durlach B project with image 0's Rb raised to 3: the EMoR curve then falls in its first
    // tenth (every image links to it).
    let dir = shared("camera/durlach");
    let text = std::fs::read_to_string(dir.join("hugin_B_commitf1242cf_upright.pto")).unwrap();
    let bad = text.replacen("Rb0.773304641246796", "Rb3", 1);
    assert_ne!(bad, text);
    let tmp = std::env::temp_dir().join(format!("arlight-falling-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let pto = tmp.join("falling.pto");
    std::fs::write(&pto, bad).unwrap();
    expect_user_error(
        &[
            "capture".as_ref(),
            "--frames".as_ref(),
            dir.as_os_str(),
            "--poses".as_ref(),
            pto.as_os_str(),
            "--out".as_ref(),
            tmp.join("x.exr").as_os_str(),
        ],
        "P1060369.JPG: the EMoR response",
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_stitch_compared_with_itself_fits_the_identity() {
    // The author's stitch resampled into 32² faces against itself: the fitted frame the identity
    // (within the search's steps), what is left the resampling (measured 0.045, 3.6 codes).
    let stitch = shared("camera/durlach/stitched_equirect_2048x1024.jpg");
    let stdout = run_clean(
        arlight()
            .args(["stitch-compare", "--size", "32", "--candidate"])
            .arg(&stitch)
            .arg("--reference")
            .arg(&stitch),
        "arlight stitch-compare failed",
    );
    let fit = |label: &str| number_after(&stdout, label);
    println!("{stdout}");
    assert!(fit("yaw").abs() < 0.15, "{stdout}");
    assert!(
        fit("pitch").abs() < 0.15 && fit("roll").abs() < 0.15,
        "{stdout}"
    );
    assert!((fit("canvas") - 1.0).abs() < 0.004, "{stdout}");
    assert!((fit("x 360° by") - 1.0).abs() < 0.004, "{stdout}");
    assert!(fit("luminance relative RMS") < 0.06, "{stdout}");
}
