//! Broken and wrong sequence files: every file of a sequence broken in every way for every command that reads it, and files that parse but hold the wrong contents.

use super::*;

#[test]
fn broken_sequence_files() {
    let mut cases = Vec::new();
    for (command, args) in sequence_commands() {
        for (how, breaker) in file_breakers() {
            cases.push(case(
                format!("{command}: sequence.json {how}"),
                &args,
                1,
                "sequence.json",
                move |d| breaker(&d.seq.join("sequence.json")),
            ));
            cases.push(case(
                format!("{command}: depth frame 2 {how}"),
                &args,
                1,
                "000002.npy",
                move |d| breaker(&d.depth(2)),
            ));
        }
        for (how, breaker) in file_breakers().into_iter().take(5) {
            cases.push(case(
                format!("{command}: rgb frame 1 {how}"),
                &args,
                1,
                "rgb/000001.png",
                move |d| breaker(&d.file("rgb", 1, "png")),
            ));
        }
    }
    // Files only some commands read.
    for (command, args) in sequence_commands() {
        if command == "infer" {
            continue;
        }
        for (how, breaker) in file_breakers().into_iter().take(4) {
            cases.push(case(
                format!("{command}: gt frame 3 {how}"),
                &args,
                1,
                "gt/000003.npy",
                move |d| breaker(&d.file("gt", 3, "npy")),
            ));
        }
    }
    for (how, breaker) in file_breakers().into_iter().take(5) {
        cases.push(case(
            format!("check: flow frame 0 {how}"),
            &["check", "{seq}"],
            1,
            "flow/000000.flo",
            move |d| breaker(&d.file("flow", 0, "flo")),
        ));
        cases.push(case(
            format!("check: dynamic mask frame 2 {how}"),
            &["check", "{seq}"],
            1,
            "dynamic/000002.png",
            move |d| breaker(&d.file("dynamic", 2, "png")),
        ));
    }
    run_cases(cases);
}

#[test]
fn wrong_contents() {
    let infer = [
        "infer",
        "--input",
        "{seq}",
        "--model",
        "{bundle}",
        "--output",
        "{dir}/out",
    ];
    let mut cases = Vec::new();
    type Edit = fn(&mut serde_json::Value);
    let json_edits: Vec<(&str, Edit, &str)> = vec![
        ("width 0", |v| v["width"] = 0.into(), "empty"),
        (
            "width 10^12",
            |v| v["width"] = 1_000_000_000_000u64.into(),
            "1000000000000x24",
        ),
        (
            "negative height",
            |v| v["height"] = (-5).into(),
            "sequence.json",
        ),
        (
            "no frames",
            |v| v["frames"] = serde_json::json!([]),
            "no frames",
        ),
        (
            "duplicate names",
            |v| v["frames"][1]["name"] = v["frames"][0]["name"].clone(),
            "duplicate",
        ),
        (
            "name with ../",
            |v| v["frames"][1]["name"] = "../x".into(),
            "frame 1",
        ),
        (
            "NaN in a pose",
            |v| v["frames"][2]["world_to_camera"][3] = "NaN".into(),
            "sequence.json",
        ),
        (
            "singular pose",
            |v| v["frames"][2]["world_to_camera"] = serde_json::json!(vec![0.0; 16]),
            "frame 2",
        ),
        (
            "fx negative",
            |v| v["intrinsics"]["fx"] = (-100.0).into(),
            "sequence.json",
        ),
        (
            "fx of 1e308",
            |v| v["intrinsics"]["fx"] = 1e308.into(),
            "field of view",
        ),
        (
            "principal point far outside",
            |v| v["intrinsics"]["cx"] = 1e6.into(),
            "principal point",
        ),
        (
            "wrong format",
            |v| v["format"] = "tcod-sequence/9".into(),
            "tcod-sequence/9",
        ),
        (
            "size differs from the files",
            |v| v["width"] = (WIDTH as u64 + 2).into(),
            "000000",
        ),
    ];
    for (command, args) in sequence_commands() {
        for (how, edit, culprit) in &json_edits {
            let edit = *edit;
            cases.push(case(
                format!("{command}: sequence.json {how}"),
                &args,
                1,
                culprit,
                move |d| edit_json(&d.seq.join("sequence.json"), edit),
            ));
        }
    }
    type Frame = fn() -> Vec<u8>;
    let depth_contents: Vec<(&str, Frame, &str)> = vec![
        (
            "int32 npy",
            || {
                npy(
                    "<i4",
                    &format!("{HEIGHT}, {WIDTH}"),
                    &[0; 4 * WIDTH * HEIGHT],
                )
            },
            "000002.npy",
        ),
        (
            "3-d npy",
            || {
                npy(
                    "<f4",
                    &format!("1, {HEIGHT}, {WIDTH}"),
                    &[0; 4 * WIDTH * HEIGHT],
                )
            },
            "000002.npy",
        ),
        ("wrong size", || npy("<f4", "4, 4", &[0; 64]), "000002.npy"),
        (
            "shape of 10^10",
            || npy("<f4", "100000, 100000", &[0; 64]),
            "000002.npy",
        ),
        (
            "fortran order",
            || {
                let mut b = f32_frame(1.0);
                let at = b.windows(5).position(|w| w == b"False").unwrap();
                b[at..at + 5].copy_from_slice(b"True ");
                b
            },
            "000002.npy",
        ),
        (
            "big-endian f8 header lies",
            || npy(">f8", &format!("{HEIGHT}, {WIDTH}"), &[0; 8]),
            "000002.npy",
        ),
    ];
    for (command, args) in sequence_commands() {
        for (how, frame, culprit) in &depth_contents {
            let frame = *frame;
            cases.push(case(
                format!("{command}: depth {how}"),
                &args,
                1,
                culprit,
                move |d| write(&d.depth(2), &frame()),
            ));
        }
    }
    // Depth values: NaN, infinity, negative and zero mean "no depth" and fuse fine; a depth of
    // 3e38 m cannot be fused into finite depth and is refused, naming the frame.
    for (value, code, culprit) in [
        (f32::NAN, 0, ""),
        (f32::INFINITY, 0, ""),
        (-2.0, 0, ""),
        (0.0, 0, ""),
        (3e38, 1, "000002"),
    ] {
        cases.push(case(
            format!("infer: depth frame 2 all {value}"),
            &infer,
            code,
            culprit,
            move |d| write(&d.depth(2), &f32_frame(value)),
        ));
    }
    // An RGB frame that is a JPEG under a .png name is named as what it is.
    cases.push(case(
        "infer: rgb is a grey image of the wrong size",
        &infer,
        1,
        "rgb/000001.png",
        |d| {
            let image = tcod_geometry::Image::<f32>::from_fn(8, 8, 3, |_, _, _| 0.5);
            tcod_data::formats::rgb::write_rgb(d.file("rgb", 1, "png"), &image).unwrap();
        },
    ));
    cases.push(case(
        "check: a JPEG saved as .png depth",
        &["check", "{seq}"],
        1,
        "JPEG",
        |d| {
            let image =
                tcod_geometry::Image::<f32>::from_fn(WIDTH, HEIGHT, 3, |x, _, _| x as f32 / 40.0);
            let jpeg = d.root.join("x.jpg");
            tcod_data::formats::rgb::write_rgb(&jpeg, &image).unwrap();
            // A sequence with png16 depth: replace frame 0's .npy by a .png holding a JPEG.
            for folder in ["depth", "gt"] {
                for i in 0..FRAMES {
                    let npy_path = d.file(folder, i, "npy");
                    let depth = tcod_data::read_depth(&npy_path).unwrap();
                    std::fs::remove_file(&npy_path).unwrap();
                    tcod_data::write_depth(d.file(folder, i, "png"), &depth).unwrap();
                }
            }
            std::fs::copy(&jpeg, d.file("depth", 1, "png")).unwrap();
            std::fs::remove_file(jpeg).unwrap();
        },
    ));
    run_cases(cases);
}
