//! Paper-style presentation of reports: a table for people, CSV and JSON for programs, and the
//! percentage change of each metric against the first prediction (as in the paper's ablation).

use crate::evaluate::{Report, METRICS};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// A report with the name of the prediction it scores.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NamedReport {
    pub name: String,
    #[serde(flatten)]
    pub report: Report,
}

/// `100·(value − base)/|base|`; `None` when the base is 0 (the change is unbounded).
pub fn percentage_change(value: f64, base: f64) -> Option<f64> {
    (base != 0.0).then(|| 100.0 * (value - base) / base.abs())
}

/// The percentage change of metric `key` against `base`; `None` when either is undefined (an
/// undefined TAE) or the base is 0.
fn change(report: &Report, base: &Report, key: &str) -> Option<f64> {
    percentage_change(report.metric(key)?, base.metric(key)?)
}

/// The header label of a metric, with its direction.
fn label(key: &str, higher_is_better: bool) -> String {
    let name = match key {
        "sd_l1" => "SD(L1)".to_string(),
        "rms_log" => "RMS(log)".to_string(),
        "d1" | "d2" | "d3" => format!("δ{}", &key[1..]),
        other => other.to_uppercase(),
    };
    format!("{name}{}", if higher_is_better { "↑" } else { "↓" })
}

/// A table for people: one row per prediction, one column per metric; later rows get a second
/// line with their percentage change against the first.
pub fn format_table(reports: &[NamedReport]) -> String {
    let name_width = reports
        .iter()
        .map(|r| r.name.chars().count())
        .max()
        .unwrap_or(0)
        .max(10)
        + 2;
    let column = 10;
    let mut out = String::new();
    let _ = write!(out, "{:<name_width$}", "prediction");
    for (key, higher) in METRICS {
        let _ = write!(out, "{:>column$}", label(key, higher));
    }
    out.push('\n');
    let base = reports.first();
    for (i, named) in reports.iter().enumerate() {
        let _ = write!(out, "{:<name_width$}", named.name);
        for (key, _) in METRICS {
            let text = named
                .report
                .metric(key)
                .map_or("n/a".to_string(), |value| format!("{value:.4}"));
            let _ = write!(out, "{text:>column$}");
        }
        out.push('\n');
        if let (Some(base), true) = (base, i > 0) {
            let _ = write!(out, "{:<name_width$}", "  change");
            for (key, _) in METRICS {
                let text = change(&named.report, &base.report, key)
                    .map_or("n/a".to_string(), |p| format!("{p:+.1}%"));
                let _ = write!(out, "{text:>column$}");
            }
            out.push('\n');
        }
    }
    if let Some(first) = base {
        let _ = writeln!(
            out,
            "\n{} frames; OPW/RTC flow: {}; TCM flow: {}; alignment: {}{}",
            first.report.frames,
            first.report.flow_source,
            first.report.tcm_flow,
            first.report.alignment,
            first
                .report
                .max_depth
                .map_or(String::new(), |m| format!("; max depth {m} m")),
        );
        for named in reports {
            let report = &named.report;
            let _ = writeln!(
                out,
                "{}: scored {} of {} frames, {:.1}% of the pixels with valid ground truth",
                named.name,
                report.scored_frames,
                report.frames,
                100.0 * report.scored_pixel_fraction
            );
        }
    }
    out
}

/// CSV with a header; with several predictions, `<metric>_change_pct` columns follow.
pub fn format_csv(reports: &[NamedReport]) -> String {
    let compare = reports.len() > 1;
    let mut header: Vec<String> = vec!["name".into(), "frames".into()];
    header.extend(METRICS.iter().map(|(k, _)| k.to_string()));
    header.extend(["flow_source", "tcm_flow", "alignment", "max_depth"].map(String::from));
    if compare {
        header.extend(METRICS.iter().map(|(k, _)| format!("{k}_change_pct")));
    }
    let quote = |text: &str| {
        if text.contains([',', '"', '\n']) {
            format!("\"{}\"", text.replace('"', "\"\""))
        } else {
            text.to_string()
        }
    };
    let mut out = header.join(",");
    out.push('\n');
    for named in reports {
        let r = &named.report;
        let mut row = vec![quote(&named.name), r.frames.to_string()];
        row.extend(
            METRICS
                .iter()
                .map(|(k, _)| r.metric(k).map_or(String::new(), |v| format!("{v}"))),
        );
        row.extend([
            quote(&r.flow_source),
            quote(&r.tcm_flow),
            quote(&r.alignment),
        ]);
        row.push(r.max_depth.map_or(String::new(), |m| m.to_string()));
        if compare {
            let base = &reports[0].report;
            row.extend(
                METRICS
                    .iter()
                    .map(|(k, _)| change(r, base, k).map_or(String::new(), |p| format!("{p}"))),
            );
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// JSON: the report itself for one prediction; for several, a list of named reports, each
/// after the first with a `change_pct` object against the first.
pub fn format_json(reports: &[NamedReport]) -> serde_json::Result<String> {
    if let [single] = reports {
        return serde_json::to_string_pretty(&single.report);
    }
    let entries: Vec<serde_json::Value> = reports
        .iter()
        .enumerate()
        .map(|(i, named)| {
            let mut value = serde_json::to_value(named)?;
            if i > 0 {
                let change: BTreeMap<&str, Option<f64>> = METRICS
                    .iter()
                    .map(|(k, _)| (*k, change(&named.report, &reports[0].report, k)))
                    .collect();
                value["change_pct"] = serde_json::to_value(change)?;
            }
            Ok(value)
        })
        .collect::<serde_json::Result<_>>()?;
    serde_json::to_string_pretty(&entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(opw: f64, tcc: f64) -> Report {
        Report {
            frames: 8,
            scored_frames: 8,
            scored_pixel_fraction: 1.0,
            skipped_frames: Vec::new(),
            opw,
            sc: 0.2,
            rtc: 0.5,
            tcc,
            tcm: 0.4,
            sd_l1: 0.01,
            rae: 0.0,
            rms: 0.1,
            rms_log: 0.02,
            d1: 0.9,
            d2: 0.95,
            d3: 1.0,
            tae: (opw < 0.15).then_some(1.5),
            flow_source: "ground-truth".into(),
            tcm_flow: "TV-L1".into(),
            alignment: "none".into(),
            max_depth: None,
        }
    }

    fn two() -> Vec<NamedReport> {
        vec![
            NamedReport {
                name: "input".into(),
                report: report(0.2, 0.5),
            },
            NamedReport {
                name: "fused, v2".into(),
                report: report(0.1, 0.6),
            },
        ]
    }

    #[test]
    fn percentage_changes_are_relative_to_the_first() {
        assert_eq!(percentage_change(0.1, 0.2), Some(-50.0));
        assert_eq!(percentage_change(1.0, 0.0), None);
        let table = format_table(&two());
        assert!(
            table.contains("-50.0%") && table.contains("+20.0%"),
            "{table}"
        );
        assert!(table.contains("OPW↓") && table.contains("δ1↑") && table.contains("n/a"));
        assert!(table.contains("8 frames; OPW/RTC flow: ground-truth; TCM flow: TV-L1"));
    }

    #[test]
    fn csv_and_json_round_trip_the_numbers() {
        let csv = format_csv(&two());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header[2], "opw");
        assert!(lines[2].starts_with("\"fused, v2\",8,0.1,"));
        let opw_change = header.iter().position(|h| *h == "opw_change_pct").unwrap();
        // The quoted name holds one comma.
        assert_eq!(lines[2].split(',').nth(opw_change + 1), Some("-50"));
        let single: Report = serde_json::from_str(&format_json(&two()[..1]).unwrap()).unwrap();
        assert_eq!(single, two()[0].report);
        let list: serde_json::Value = serde_json::from_str(&format_json(&two()).unwrap()).unwrap();
        assert_eq!(list[1]["name"], "fused, v2");
        assert_eq!(list[1]["change_pct"]["opw"], -50.0);
        assert_eq!(list[1]["change_pct"]["rae"], serde_json::Value::Null);
        assert!(list[0].get("change_pct").is_none());
        // An undefined TAE is null in JSON, empty in CSV and n/a in the table, and so is its
        // change.
        assert_eq!(list[0]["tae"], serde_json::Value::Null);
        assert_eq!(list[1]["tae"], 1.5);
        assert_eq!(list[1]["change_pct"]["tae"], serde_json::Value::Null);
        let tae = header.iter().position(|h| *h == "tae").unwrap();
        assert_eq!(lines[1].split(',').nth(tae), Some(""));
        assert_eq!(lines[2].split(',').nth(tae + 1), Some("1.5"));
        assert!(format_table(&two()).contains("TAE↓"));
    }
}
