//! `docs/results.md`: the headline numbers of the last quick and full runs, rendered from
//! their `summary.json` after every `reproduce`, with the commit and machine each ran on. No
//! figure of it is written by hand.

use std::path::Path;

use anyhow::Result;
use serde_json::Value;

/// Where the page goes, relative to the workspace root.
pub const PAGE: &str = "docs/results.md";

/// Rewrites the page from `experiments/results/{quick,full}/summary.json` under `root`.
pub fn write_results_page(root: &Path) -> Result<()> {
    let read = |profile: &str| -> Option<Value> {
        let p = root
            .join("experiments/results")
            .join(profile)
            .join("summary.json");
        serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()
    };
    let previous = std::fs::read_to_string(root.join(PAGE)).ok();
    let page = render_keeping(
        read("quick").as_ref(),
        read("full").as_ref(),
        previous.as_deref(),
    );
    energymap_formats::io::write_text(&root.join(PAGE), &page)?;
    Ok(())
}

/// [`render`], a run without its summary here (a full run made on another checkout, say)
/// keeping its column from the `previous` page rather than losing it: the page is the only
/// record of that run left in this checkout. Rows the previous page lacks show "-".
pub fn render_keeping(
    quick: Option<&Value>,
    full: Option<&Value>,
    previous: Option<&str>,
) -> String {
    let kept = previous.map(columns_of).unwrap_or_default();
    let mut page = render(quick, full);
    let mut carried = Vec::new();
    for (column, run, name) in [(1, quick, "quick"), (2, full, "full")] {
        if run.is_some() || kept.is_empty() {
            continue;
        }
        carried.push(name);
        page = page
            .lines()
            .map(|line| match split_row(line) {
                Some(cells) if cells.len() == 3 && kept.contains_key(&cells[0]) => {
                    let mut cells = cells;
                    cells[column] = kept[&cells[0]][column - 1].clone();
                    format!("| {} |", cells.join(" | "))
                }
                _ => line.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
    }
    if !carried.is_empty() {
        page.push_str(&format!(
            "\nThe {} column is kept from this page as it stood: this checkout has no summary of \
             that run, and rows added since show \"-\".\n",
            carried.join(" and ")
        ));
    }
    page
}

/// The quick and full cells of a page's rows, by label.
fn columns_of(page: &str) -> std::collections::HashMap<String, [String; 2]> {
    page.lines()
        .filter_map(split_row)
        .filter(|cells| cells.len() == 3 && !cells[0].is_empty() && !cells[1].starts_with("---"))
        .map(|c| (c[0].clone(), [c[1].clone(), c[2].clone()]))
        .collect()
}

/// The cells of a table row, trimmed.
fn split_row(line: &str) -> Option<Vec<String>> {
    let inner = line.strip_prefix('|')?.strip_suffix('|')?;
    Some(inner.split('|').map(|c| c.trim().to_string()).collect())
}

/// One row: its label, the JSON pointer of its number in `results`, how to show it.
struct Row {
    label: &'static str,
    pointers: &'static [&'static str],
    unit: Unit,
}

#[derive(Clone, Copy)]
enum Unit {
    /// A fraction shown as a percentage.
    Share,
    /// Already a percentage.
    Percent,
    Seconds,
    /// Shown as it is.
    Number,
}

const ROWS: &[Row] = &[
    Row {
        label: "synthetic validation MARE (own encoder / EfficientNet-Lite0)",
        pointers: &["/map_building/val_mare", "/map_building/lite_val_mare"],
        unit: Unit::Share,
    },
    Row {
        label: "garden (Husky): applied directly, own / Lite0",
        pointers: &[
            "/finetune_new_robot/mare_before",
            "/finetune_new_robot/lite_mare_before",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "garden: fine-tuned on 4 images, own / Lite0",
        pointers: &[
            "/finetune_new_robot/mare_after",
            "/finetune_new_robot/lite_mare_after",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "real held-out tiles: applied directly / fine-tuned",
        pointers: &["/real_imagery/mare_before", "/real_imagery/mare_after"],
        unit: Unit::Share,
    },
    Row {
        label: "real held-out tiles, Lite0: applied directly / fine-tuned",
        pointers: &[
            "/real_imagery/lite/mare_before",
            "/real_imagery/lite/mare_after",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "real held-out tiles: the GP from the same transects",
        pointers: &["/real_imagery/mare_gp"],
        unit: Unit::Share,
    },
    Row {
        label: "held-out transects / similar area",
        pointers: &["/heldout_transects/mare", "/similar_area/mare"],
        unit: Unit::Share,
    },
    Row {
        label: "fusion: early / late",
        pointers: &["/fusion_ablation/early_mare", "/fusion_ablation/late_mare"],
        unit: Unit::Share,
    },
    Row {
        label: "fusion, Lite0: early / late",
        pointers: &[
            "/fusion_ablation/lite_early_mare",
            "/fusion_ablation/lite_late_mare",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "real held-out tiles: wrong traversability, applied directly / fine-tuned (share of pixels)",
        pointers: &[
            "/real_imagery/wrong_traversability_pixels_before",
            "/real_imagery/wrong_traversability_pixels_after",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "the GP on the cornfield: 1 % uniform / transects",
        pointers: &["/gp_sampling/uniform_mare", "/gp_sampling/transect_mare"],
        unit: Unit::Share,
    },
    Row {
        label: "path planning: median savings over the shortest path / regret",
        pointers: &[
            "/path_planning/savings_pct_median",
            "/path_planning/regret_pct_median",
        ],
        unit: Unit::Percent,
    },
    Row {
        label: "measurement ablation: constant 400 J/m in, mean out / doubled inputs, ratio out",
        pointers: &[
            "/measurement_ablation/const400_output_mean",
            "/measurement_ablation/x2_ratio",
        ],
        unit: Unit::Number,
    },
    Row {
        label: "similar area, pooled head: error with 4 / 16 / 32 transects per image",
        pointers: &[
            "/head_ablation/density/0/points/1/mare",
            "/head_ablation/density/0/points/4/mare",
            "/head_ablation/density/0/points/5/mare",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "similar area, pooled head on the most likely segment: the same",
        pointers: &[
            "/head_ablation/density/1/points/1/mare",
            "/head_ablation/density/1/points/4/mare",
            "/head_ablation/density/1/points/5/mare",
        ],
        unit: Unit::Share,
    },
    // The uncertainty table's rows: per site the network's 8-view spread on its own
    // encoder and on Lite0, the GP read as a Gaussian and calibrated, then the networks'
    // variance head on its own encoder and on Lite0.
    Row {
        label: "synthetic: share inside the 90 % interval, network own / Lite0 (target 85-95 %)",
        pointers: &[
            "/uncertainty/rows/0/inside_90",
            "/uncertainty/rows/1/inside_90",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "real tiles 5-6: share inside the 90 % interval, network own / Lite0",
        pointers: &[
            "/uncertainty/rows/6/inside_90",
            "/uncertainty/rows/7/inside_90",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "variance head (1 pass): share inside the 90 % interval, synthetic own / Lite0, real own / Lite0",
        pointers: &[
            "/uncertainty/rows/4/inside_90",
            "/uncertainty/rows/5/inside_90",
            "/uncertainty/rows/10/inside_90",
            "/uncertainty/rows/11/inside_90",
        ],
        unit: Unit::Share,
    },
    // The active-sampling rules in order: random, GP variance, network uncertainty, suggest.
    Row {
        label: "suggest: share of random's metres to reach its final error, synthetic / real (target <= 50 %)",
        pointers: &[
            "/active_sampling/rules/3/share_of_random_metres",
            "/active_sampling/rules/7/share_of_random_metres",
        ],
        unit: Unit::Share,
    },
    Row {
        label: "GP variance rule: the same, synthetic / real",
        pointers: &[
            "/active_sampling/rules/1/share_of_random_metres",
            "/active_sampling/rules/5/share_of_random_metres",
        ],
        unit: Unit::Share,
    },
];

/// The page for the two runs (either may be missing).
pub fn render(quick: Option<&Value>, full: Option<&Value>) -> String {
    let mut s = String::from(
        "# Results\n\nGenerated by `cargo xtask reproduce` from `experiments/results/<profile>/summary.json` \
         after every run: do not edit by hand. Errors are mean absolute relative errors over the \
         evaluated pixels. What each experiment measures: [method.md](method.md); each run's own \
         report is `experiments/results/<profile>/report.md`.\n\n",
    );
    s.push_str("| | quick | full |\n|---|---|---|\n");
    for row in ROWS {
        let cell = |run: Option<&Value>| {
            let values: Vec<String> = row
                .pointers
                .iter()
                .map(|p| {
                    run.and_then(|r| r.pointer(&format!("/results{p}")))
                        .and_then(Value::as_f64)
                        .map_or_else(|| "-".to_string(), |v| show(v, row.unit))
                })
                .collect();
            values.join(" / ")
        };
        s.push_str(&format!(
            "| {} | {} | {} |\n",
            row.label,
            cell(quick),
            cell(full)
        ));
    }
    let meta = |run: Option<&Value>, key: &str| {
        run.and_then(|r| r.get(key))
            .and_then(|v| {
                v.as_str()
                    .map(str::to_string)
                    .or_else(|| v.as_f64().map(|x| show(x, Unit::Seconds)))
            })
            .unwrap_or_else(|| "not recorded".into())
    };
    for (label, key) in [
        ("wall time of the run", "seconds"),
        ("commit", "commit"),
        ("machine", "machine"),
    ] {
        s.push_str(&format!(
            "| {label} | {} | {} |\n",
            meta(quick, key),
            meta(full, key)
        ));
    }
    s.push_str(
        "\nA run that kept a stage (its inputs unchanged) reports that stage's earlier numbers; \
         `--force` reruns every stage. The wall time counts only the stages the run itself did.\n",
    );
    s
}

fn show(v: f64, unit: Unit) -> String {
    match unit {
        Unit::Share => format!("{:.2} %", 100.0 * v),
        Unit::Percent => format!("{v:.2} %"),
        Unit::Seconds => format!("{v:.0} s"),
        Unit::Number => format!("{v:.1}"),
    }
}

/// The commit the workspace is at (with `-dirty` for uncommitted changes), if git says.
pub fn commit(root: &Path) -> Option<String> {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(root)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let hash = git(&["rev-parse", "--short", "HEAD"])?;
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    Some(if dirty { format!("{hash}-dirty") } else { hash })
}

/// The CPU model and its cores, from /proc/cpuinfo.
pub fn machine() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let model = info
        .lines()
        .find(|l| l.starts_with("model name"))?
        .split(':')
        .nth(1)?
        .trim()
        .to_string();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Some(format!("{model}, {cores} cores"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_shows_each_run_and_marks_what_it_lacks() {
        let quick = serde_json::json!({
            "seconds": 470.2, "commit": "abc1234", "machine": "AMD EPYC, 2 cores",
            "results": { "map_building": { "val_mare": 0.035, "lite_val_mare": 0.0321 },
                         "path_planning": { "savings_pct_median": 0.93, "regret_pct_median": 0.25 } }
        });
        let page = render(Some(&quick), None);
        assert!(page.contains("| synthetic validation MARE (own encoder / EfficientNet-Lite0) | 3.50 % / 3.21 % | - / - |"), "{page}");
        assert!(page.contains("| 0.93 % / 0.25 % | - / - |"));
        assert!(page.contains("| commit | abc1234 | not recorded |"));
        assert!(page.contains("| wall time of the run | 470 s | not recorded |"));
    }

    #[test]
    fn a_run_without_its_summary_keeps_its_column_from_the_previous_page() {
        let old = serde_json::json!({
            "seconds": 3235.0, "commit": "f00d123",
            "results": { "map_building": { "val_mare": 0.0172, "lite_val_mare": 0.0166 } }
        });
        let previous = render(None, Some(&old));
        let quick = serde_json::json!({
            "seconds": 470.2, "commit": "abc1234",
            "results": { "map_building": { "val_mare": 0.035, "lite_val_mare": 0.0321 } }
        });
        let page = render_keeping(Some(&quick), None, Some(&previous));
        assert!(page.contains("| synthetic validation MARE (own encoder / EfficientNet-Lite0) | 3.50 % / 3.21 % | 1.72 % / 1.66 % |"), "{page}");
        assert!(page.contains("| commit | abc1234 | f00d123 |"), "{page}");
        assert!(
            page.contains("The full column is kept from this page"),
            "{page}"
        );
        // Kept once, the page keeps the same column again, and a summary replaces it.
        assert_eq!(render_keeping(Some(&quick), None, Some(&page)), page);
        let fresh = render_keeping(Some(&quick), Some(&quick), Some(&page));
        assert_eq!(fresh, render(Some(&quick), Some(&quick)));
    }
}
