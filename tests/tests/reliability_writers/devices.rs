//! A device index is for CUDA only: `flex:99` names no device and is refused naming it, rather
//! than silently running on the one CPU device.

use super::*;

pub fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for device in [
        "flex:99",
        "flex:1",
        "cpu:3",
        "ndarray:2",
        "wgpu:1",
        "flex:x",
    ] {
        cases.push(case(format!("infer --device {device}"), move |dir| {
            let out = dir.join("out");
            let mut args = Writer::Infer.args(&out);
            args.extend(["--device".into(), device.into()]);
            let output = run(&args);
            let stderr = String::from_utf8_lossy(&output.stderr);
            if code_of(&output)? != 1 || !stderr.contains(device) {
                return Err(format!("not refused naming {device}: {stderr}"));
            }
            if out.exists() {
                return Err("an output was written".into());
            }
            Ok(())
        }));
    }
    cases.push(case("infer --device flex:0", |dir| {
        let out = dir.join("out");
        let mut args = Writer::Infer.args(&out);
        args.extend(["--device".into(), "flex:0".into()]);
        let output = run(&args);
        if code_of(&output)? != 0 || !out.join("summary.json").exists() {
            return Err(String::from_utf8_lossy(&output.stderr).into_owned());
        }
        Ok(())
    }));
    cases
}
