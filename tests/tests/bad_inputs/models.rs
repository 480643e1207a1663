//! Broken model bundles and weight files: `infer`, `model` and `export` on truncated, mislabelled, poisoned and mismatched weights.

use super::*;

#[test]
fn broken_models() {
    let infer: Vec<&str> = vec![
        "infer",
        "--input",
        "{seq}",
        "--model",
        "{bundle}",
        "--output",
        "{dir}/out",
    ];
    let forward: Vec<&str> = vec![
        "model",
        "forward",
        "--net",
        "temporal",
        "--weights",
        "{bundle}/temporal.safetensors",
        "--input",
        "{dir}/inputs.safetensors",
        "--output",
        "{dir}/alpha.safetensors",
    ];
    let export: Vec<&str> = vec![
        "export",
        "--temporal",
        "{bundle}/temporal.safetensors",
        "--spatial",
        "{bundle}/spatial.safetensors",
        "--out",
        "{dir}/exported",
    ];
    let with_inputs = |d: &CaseDirs| forward_inputs(&d.root.join("inputs.safetensors"), 8, 8, 0.5);
    let mut cases = Vec::new();
    for (how, breaker) in file_breakers() {
        cases.push(case(
            format!("infer: manifest.json {how}"),
            &infer,
            1,
            "manifest.json",
            move |d| breaker(&d.bundle.join("manifest.json")),
        ));
        for (command, args) in [
            ("infer", &infer),
            ("forward", &forward),
            ("export", &export),
        ] {
            cases.push(case(
                format!("{command}: temporal.safetensors {how}"),
                args,
                1,
                "temporal.safetensors",
                move |d| {
                    with_inputs(d);
                    breaker(&d.bundle.join("temporal.safetensors"))
                },
            ));
        }
    }
    type Weights = fn(&Path);
    let weight_edits: Vec<(&str, Weights, &str)> = vec![
        (
            "a NaN weight",
            |p| poison_weights(p, f32::NAN),
            "non-finite",
        ),
        (
            "an infinite weight",
            |p| poison_weights(p, f32::INFINITY),
            "non-finite",
        ),
        (
            "an int32 tensor",
            |p| {
                edit_header(p, |h| {
                    let key = first_tensor(h);
                    h[&key]["dtype"] = "I32".into();
                })
            },
            "non-float",
        ),
        (
            "a state_dict wrapper",
            |p| {
                edit_header(p, |h| {
                    let keys: Vec<String> =
                        h.keys().filter(|k| *k != "__metadata__").cloned().collect();
                    for key in keys {
                        let value = h.remove(&key).unwrap();
                        h.insert(format!("state_dict.{key}"), value);
                    }
                })
            },
            "state_dict",
        ),
        (
            "a wrong shape",
            |p| {
                edit_header(p, |h| {
                    let key = first_weight(h);
                    let shape: Vec<u64> = h[&key]["shape"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_u64().unwrap())
                        .collect();
                    let total: u64 = shape.iter().product();
                    h[&key]["shape"] = serde_json::json!([total]);
                })
            },
            "shape",
        ),
        (
            "a header length of 2^63",
            |p| {
                let mut bytes = std::fs::read(p).unwrap();
                bytes[..8].copy_from_slice(&(1u64 << 63).to_le_bytes());
                write(p, &bytes);
            },
            "header length",
        ),
        (
            "a missing tensor",
            |p| {
                edit_header(p, |h| {
                    let key = first_weight(h);
                    let value = h.remove(&key).unwrap();
                    h.insert(format!("{key}_renamed"), value);
                })
            },
            "missing",
        ),
        (
            "the other network's weights",
            |p| {
                let spatial = p.with_file_name("spatial.safetensors");
                std::fs::copy(spatial, p).unwrap();
            },
            "temporal.safetensors",
        ),
    ];
    for (command, args) in [
        ("infer", &infer),
        ("forward", &forward),
        ("export", &export),
    ] {
        for (how, edit, culprit) in &weight_edits {
            let edit = *edit;
            cases.push(case(
                format!("{command}: temporal weights with {how}"),
                args,
                1,
                culprit,
                move |d| {
                    with_inputs(d);
                    edit(&d.bundle.join("temporal.safetensors"))
                },
            ));
        }
    }
    cases.push(case(
        "infer: manifest names a file outside the bundle",
        &infer,
        1,
        "manifest.json",
        |d| {
            edit_json(&d.bundle.join("manifest.json"), |v| {
                v["temporal"]["file"] = "../temporal.safetensors".into()
            })
        },
    ));
    cases.push(case(
        "export --half: a weight beyond f16",
        &[
            "export",
            "--half",
            "--temporal",
            "{bundle}/temporal.safetensors",
            "--spatial",
            "{bundle}/spatial.safetensors",
            "--out",
            "{dir}/half",
        ],
        1,
        "f16",
        |d| poison_weights(&d.bundle.join("temporal.safetensors"), 1e6),
    ));
    for (how, make) in [
        (
            "garbage",
            (|p: &Path| write(p, b"not a tensor file at all")) as fn(&Path),
        ),
        ("no obv_depth", |p| {
            edit_header(p, |h| {
                h.remove("obv_depth");
            })
        }),
        ("a 3-d tensor", |p| {
            edit_header(p, |h| {
                h["obv_depth"]["shape"] = serde_json::json!([1, 8, 8])
            })
        }),
        ("mismatched sizes", |p| {
            edit_header(p, |h| {
                h["obv_rgb"]["shape"] = serde_json::json!([1, 3, 4, 16])
            })
        }),
        ("a FIFO", replace_with_fifo),
    ] {
        cases.push(case(
            format!("forward: inputs with {how}"),
            &forward,
            1,
            "inputs.safetensors",
            move |d| {
                with_inputs(d);
                make(&d.root.join("inputs.safetensors"))
            },
        ));
    }
    run_cases(cases);
}
