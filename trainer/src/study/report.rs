//! The study's report: `report.md` with the tables, `csv/` with every number, and
//! `figures/` (PNG and SVG): convergence curves, ablation bars, trajectories per
//! encounter type and traffic density, and the metric heatmaps.

use super::trajectory;
use super::{EvalRecord, Group, Kind, Method, Study, TrainRecord};
use crate::checkpoint::write_atomic;
use crate::eval::Artefact;
use crate::figure::{
    BarChart, BarGroup, ColorScale, Heatmap, LineChart, Scene, Series, series_color,
};
use anyhow::{Context, Result};
use portpilot_sim::metrics::Summary;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A metric of the tables: its CSV key, how to read it off a summary, and whether it is
/// a fraction shown in percent.
struct Metric {
    key: &'static str,
    get: fn(&Summary) -> Option<f64>,
    percent: bool,
}

const METRICS: [Metric; 12] = [
    Metric {
        key: "success_rate",
        get: |s| Some(s.success_rate),
        percent: true,
    },
    Metric {
        key: "collision_rate",
        get: |s| Some(s.collision_rate),
        percent: true,
    },
    Metric {
        key: "timeout_rate",
        get: |s| Some(s.timeout_rate),
        percent: true,
    },
    Metric {
        key: "min_passing_distance_m",
        get: |s| s.min_passing_distance_m,
        percent: false,
    },
    Metric {
        key: "mean_duration_steps",
        get: |s| Some(s.mean_duration_steps),
        percent: false,
    },
    Metric {
        key: "rule13_overtaking_clearance_rate",
        get: |s| s.rule13_overtaking_clearance_rate,
        percent: true,
    },
    Metric {
        key: "rule14_headon_starboard_rate",
        get: |s| s.rule14_headon_starboard_rate,
        percent: true,
    },
    Metric {
        key: "rule15_crossing_yield_rate",
        get: |s| s.rule15_crossing_yield_rate,
        percent: true,
    },
    Metric {
        key: "parallel_safe_distance_rate",
        get: |s| s.parallel_safe_distance_rate,
        percent: true,
    },
    Metric {
        key: "rule17_stand_on_rate",
        get: |s| s.rule17_stand_on_rate,
        percent: true,
    },
    Metric {
        key: "rule8_early_apparent_rate",
        get: |s| s.rule8_early_apparent_rate,
        percent: true,
    },
    Metric {
        key: "domain_violation_rate",
        get: |s| Some(s.domain_violation_rate),
        percent: true,
    },
];

/// The paper's algorithm-comparison table: (method, stage) -> [success, collision, min
/// passing distance, duration, generalisation] as (mean, std).
fn paper(method: &str, stage: &str) -> Option<[(f64, f64); 5]> {
    let t = |v: [f64; 10]| {
        Some([
            (v[0], v[1]),
            (v[2], v[3]),
            (v[4], v[5]),
            (v[6], v[7]),
            (v[8], v[9]),
        ])
    };
    match (method, stage) {
        ("proposed", "1") => t([96.2, 2.1, 2.1, 1.0, 2.2, 0.4, 82.4, 6.7, 91.3, 3.2]),
        ("sac", "1") => t([94.1, 2.8, 2.3, 1.4, 2.2, 0.4, 80.5, 7.1, 89.4, 4.2]),
        ("ddpg", "1") => t([87.9, 4.5, 8.9, 3.1, 2.5, 0.7, 102.3, 10.1, 76.2, 6.3]),
        ("ppo", "1") => t([90.6, 3.8, 6.4, 2.9, 2.8, 0.5, 93.7, 7.9, 81.1, 4.6]),
        ("proposed", "2") => t([90.5, 3.3, 4.0, 1.8, 2.8, 0.3, 96.7, 7.5, 88.9, 3.9]),
        ("sac", "2") => t([87.3, 4.1, 4.2, 3.1, 2.7, 0.5, 100.2, 8.6, 80.6, 5.5]),
        ("ddpg", "2") => t([68.5, 5.7, 21.3, 6.4, 2.1, 0.6, 126.1, 11.8, 60.9, 7.3]),
        ("ppo", "2") => t([83.7, 4.6, 12.1, 4.3, 2.5, 0.5, 108.5, 8.6, 74.4, 6.1]),
        ("proposed", "3") => t([85.6, 4.0, 6.3, 2.2, 3.5, 0.4, 109.9, 9.1, 85.2, 4.7]),
        ("sac", "3") => t([78.2, 6.2, 18.1, 5.4, 2.5, 0.6, 121.8, 10.4, 69.8, 7.9]),
        ("ddpg", "3") => t([55.7, 7.1, 34.5, 7.3, 1.9, 0.5, 139.6, 12.7, 49.3, 8.4]),
        ("ppo", "3") => t([70.2, 5.7, 16.8, 4.7, 2.4, 0.5, 123.1, 9.4, 66.7, 7.4]),
        _ => None,
    }
}

/// Mean and sample standard deviation (0 for one value), and the count.
pub fn mean_std(v: &[f64]) -> (f64, f64, usize) {
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    (m, var.sqrt(), n)
}

/// Every evaluation indexed by (method, suite), one summary per seed.
type Index<'a> = BTreeMap<(&'a str, &'a str), Vec<&'a EvalRecord>>;

fn index(evals: &[EvalRecord]) -> Index<'_> {
    let mut ix: Index<'_> = BTreeMap::new();
    for e in evals {
        ix.entry((e.method.as_str(), e.suite.as_str()))
            .or_default()
            .push(e);
    }
    ix
}

/// (mean, std, n) of a metric over seeds, in display units.
fn stat(ix: &Index<'_>, method: &str, suite: &str, m: &Metric) -> Option<(f64, f64, usize)> {
    let recs = ix.get(&(method, suite))?;
    let scale = if m.percent { 100.0 } else { 1.0 };
    let v: Vec<f64> = recs
        .iter()
        .filter_map(|r| (m.get)(&r.summary))
        .map(|x| x * scale)
        .collect();
    (!v.is_empty()).then(|| mean_std(&v))
}

fn cell(s: Option<(f64, f64, usize)>) -> String {
    match s {
        Some((m, sd, n)) if n > 1 => format!("{m:.1} ± {sd:.1}"),
        Some((m, _, _)) => format!("{m:.1}"),
        None => "—".into(),
    }
}

fn metric(key: &str) -> &'static Metric {
    METRICS.iter().find(|m| m.key == key).unwrap_or(&METRICS[0])
}

fn figure(scene: &Scene, dir: &Path, stem: &str) -> Result<String> {
    std::fs::create_dir_all(dir)?;
    scene
        .write_files(&dir.join(stem))
        .with_context(|| format!("writing figure {stem}"))?;
    Ok(format!(
        "![{stem}](figures/{stem}.png) ([SVG](figures/{stem}.svg))"
    ))
}

/// One training run's convergence: (steps, success, collision, reward) per logged row.
fn read_curve(path: &Path) -> Vec<[f64; 4]> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    let mut lines = text.lines();
    let Some(head) = lines.next() else {
        return Vec::new();
    };
    let cols: Vec<&str> = head.split(',').collect();
    let find = |names: &[&str]| cols.iter().position(|c| names.contains(c));
    let (Some(st), Some(su), Some(co)) = (
        find(&["steps"]),
        find(&["success_rate"]),
        find(&["collision_rate"]),
    ) else {
        return Vec::new();
    };
    let rw = find(&["mean_episode_reward"]);
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let g = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok());
            Some([g(st)?, g(su)?, g(co)?, rw.and_then(g).unwrap_or(f64::NAN)])
        })
        .collect()
}

/// Linear interpolation of a curve's column at `x` (`None` outside its range).
fn interp(c: &[[f64; 4]], col: usize, x: f64) -> Option<f64> {
    let first = c.first()?;
    if x < first[0] {
        return None;
    }
    let k = c.partition_point(|r| r[0] < x);
    let b = c.get(k)?;
    if k == 0 || b[0] == x {
        return Some(b[col]);
    }
    let a = &c[k - 1];
    let t = (x - a[0]) / (b[0] - a[0]);
    Some(a[col] + t * (b[col] - a[col]))
}

/// Writes the report and its files; returns the report's path.
///
/// # Errors
///
/// If a file cannot be written.
pub fn write(
    study: &Study,
    methods: &[Method],
    trained: &BTreeMap<(String, u64), TrainRecord>,
    evals: &[EvalRecord],
) -> Result<PathBuf> {
    let dir = &study.dir;
    let figs = dir.join("figures");
    let csv = dir.join("csv");
    std::fs::create_dir_all(&csv)?;
    let ix = index(evals);
    let mut md = String::new();
    let cfg = &study.cfg;
    let train_s: f64 = trained.values().map(|t| t.wall_s).sum();
    let eval_s: f64 = evals.iter().map(|e| e.wall_s).sum();
    let _ = writeln!(md, "# portpilot study\n");
    let _ = writeln!(
        md,
        "Command: `portpilot-trainer study --out {}{} --seeds {}`. {} agent steps per run, \
         {} USV-episodes per suite and seed on the held-out evaluation stream (seed {}). \
         Compute, as the sum of run times: training {:.1} min, evaluation {:.1} min, total \
         **{:.1} min** on {} threads (the SAC and DDPG runs, whose gradient steps use one \
         core, train that many at a time, so they occupy the machine for less).\n",
        dir.display(),
        if cfg.quick { " --quick" } else { "" },
        cfg.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(","),
        cfg.total_steps,
        cfg.eval_episodes,
        cfg.eval_seed,
        train_s / 60.0,
        eval_s / 60.0,
        (train_s + eval_s) / 60.0,
        cfg.threads
    );
    if cfg.quick {
        let _ = writeln!(
            md,
            "**Quick mode**: toy budgets that exercise the pipeline; the numbers mean nothing.\n"
        );
    }
    let pending: Vec<String> = methods
        .iter()
        .filter_map(|m| {
            let want = study.seeds_of(m);
            let have = want
                .iter()
                .filter(|&&k| {
                    m.suites.iter().all(|su| {
                        ix.get(&(m.id, *su))
                            .is_some_and(|v| v.iter().any(|e| e.seed == k))
                    })
                })
                .count();
            (have < want.len()).then(|| format!("{} ({} of {} seeds)", m.label, have, want.len()))
        })
        .collect();
    if !pending.is_empty() {
        let _ = writeln!(
            md,
            "**Not finished yet** (the study continues where it stopped): {}.\n",
            pending.join(", ")
        );
    }
    let _ = writeln!(
        md,
        "Cells are mean ± standard deviation over training seeds; paper values in brackets. \
         Stage 1, 2, 3 are the hardest sub-stages 1b, 2b, 3. The generalisation score is the \
         success rate on the stage's mirrored port (an unseen geometry).\n"
    );

    // 1. The algorithm comparison.
    let _ = writeln!(md, "## Algorithm comparison\n");
    let comp: Vec<&Method> = methods
        .iter()
        .filter(|m| m.group != Group::Ablation)
        .collect();
    for stage in ["1", "2", "3"] {
        let mirrored = match stage {
            "1" => "1b-mirrored",
            "2" => "2b-mirrored",
            _ => "3-mirrored",
        };
        let _ = writeln!(
            md,
            "### Stage {stage}\n\n| Method | Success (%) | Collision (%) | Min. passing dist. (m) | Duration (steps) | Generalisation (%) | Rule 13 / 14 / 15 / parallel / 17 / 8 (%) |\n|---|---|---|---|---|---|---|"
        );
        for m in &comp {
            let p = paper(m.id, stage);
            let with = |v: String, k: usize| match p {
                Some(p) => format!("{v} ({:.1} ± {:.1})", p[k].0, p[k].1),
                None => v,
            };
            let rules: Vec<String> = METRICS[5..]
                .iter()
                .map(|mm| {
                    stat(&ix, m.id, stage, mm).map_or("—".into(), |s| format!("{:.0}", s.0))
                })
                .collect();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                m.label,
                with(cell(stat(&ix, m.id, stage, metric("success_rate"))), 0),
                with(cell(stat(&ix, m.id, stage, metric("collision_rate"))), 1),
                with(
                    cell(stat(&ix, m.id, stage, metric("min_passing_distance_m"))),
                    2
                ),
                with(
                    cell(stat(&ix, m.id, stage, metric("mean_duration_steps"))),
                    3
                ),
                with(cell(stat(&ix, m.id, mirrored, metric("success_rate"))), 4),
                rules.join(" / ")
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(
        md,
        "The paper's passing distances (2–3.5 m) and durations (80–140 steps) come from its Unity \
         scenes; ours are centre-to-centre distances in metres and 0.5 s ticks on routes of \
         300–800 m, so only the orderings compare.\n"
    );

    // 2. Generalisation.
    let _ = writeln!(
        md,
        "## Generalisation (success / collision, %)\n\n| Method | 1b mirrored | 2b mirrored | 3 mirrored | Rotterdam 6v6 | Rotterdam 12v12 |\n|---|---|---|---|---|---|"
    );
    for m in methods {
        let cells: Vec<String> = [
            "1b-mirrored",
            "2b-mirrored",
            "3-mirrored",
            "3-6v6",
            "3-12v12",
        ]
        .iter()
        .map(|s| {
            match (
                stat(&ix, m.id, s, metric("success_rate")),
                stat(&ix, m.id, s, metric("collision_rate")),
            ) {
                (Some(a), Some(b)) => format!("{} / {}", cell(Some(a)), cell(Some(b))),
                _ => "—".into(),
            }
        })
        .collect();
        let _ = writeln!(md, "| {} | {} |", m.label, cells.join(" | "));
    }
    let _ = writeln!(md);

    // 2b. Multi-vessel encounters.
    let multi: Vec<&Method> = methods
        .iter()
        .filter(|m| super::MULTI_SUITES.iter().all(|s| m.suites.contains(s)))
        .collect();
    if !multi.is_empty() {
        let _ = writeln!(
            md,
            "## Multi-vessel encounters (success / collision / ship-domain violation, %)\n\n\
             Open water in the outer harbour of Los Angeles, two or three targets conflicting \
             at once from different sectors (`sim/scenarios/multi/`).\n\n| Method | {} |\n|---|{}",
            super::MULTI_SUITES.join(" | "),
            "---|".repeat(super::MULTI_SUITES.len())
        );
        for m in multi {
            let cells: Vec<String> = super::MULTI_SUITES
                .iter()
                .map(|s| {
                    let v = |k| stat(&ix, m.id, s, metric(k));
                    match (
                        v("success_rate"),
                        v("collision_rate"),
                        v("domain_violation_rate"),
                    ) {
                        (Some(a), Some(b), Some(c)) => {
                            format!("{} / {} / {}", cell(Some(a)), cell(Some(b)), cell(Some(c)))
                        }
                        _ => "—".into(),
                    }
                })
                .collect();
            let _ = writeln!(md, "| {} | {} |", m.label, cells.join(" | "));
        }
        let _ = writeln!(md);
    }

    // 3. Ablations.
    let _ = writeln!(
        md,
        "## Ablations\n\nThe first rows are trained with the full curriculum (or none) and \
         evaluated in stage 3; the stage-isolated rows are trained and evaluated in their own \
         stage (the stage-3-isolated run is the no-curriculum run).\n\n| Configuration | Suite | Success (%) | Collision (%) | Min. passing dist. (m) | Rule 13 (%) | Rule 14 (%) | Rule 15 (%) | Parallel safe (%) | Rule 17 (%) | Rule 8 (%) |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let ablation_rows: Vec<(&Method, &str)> = methods
        .iter()
        .filter(|m| m.id == "proposed" || m.group == Group::Ablation)
        .map(|m| {
            (
                m,
                if m.suites.contains(&"3") {
                    "3"
                } else {
                    m.suites[0]
                },
            )
        })
        .collect();
    for (m, suite) in &ablation_rows {
        let c: Vec<String> = [
            "success_rate",
            "collision_rate",
            "min_passing_distance_m",
            "rule13_overtaking_clearance_rate",
            "rule14_headon_starboard_rate",
            "rule15_crossing_yield_rate",
            "parallel_safe_distance_rate",
            "rule17_stand_on_rate",
            "rule8_early_apparent_rate",
        ]
        .iter()
        .map(|k| cell(stat(&ix, m.id, suite, metric(k))))
        .collect();
        let _ = writeln!(md, "| {} | {} | {} |", m.label, suite, c.join(" | "));
    }
    let _ = writeln!(md);

    // 4. Compute.
    let _ = writeln!(
        md,
        "## Compute\n\n| Method | Runs | Agent steps per run | Mean training time (min) | Steps/s |\n|---|---|---|---|---|"
    );
    for m in methods {
        let runs: Vec<&TrainRecord> = trained.values().filter(|t| t.method == m.id).collect();
        if runs.is_empty() {
            continue;
        }
        let (w, _, n) = mean_std(&runs.iter().map(|t| t.wall_s).collect::<Vec<_>>());
        let steps = runs.iter().map(|t| t.steps).max().unwrap_or(0);
        let _ = writeln!(
            md,
            "| {} | {n} | {steps} | {:.1} | {:.0} |",
            m.label,
            w / 60.0,
            steps as f64 / w.max(1e-9)
        );
    }
    let _ = writeln!(md);

    // CSVs.
    let mut all = String::from("method,seed,suite,episodes,wall_s");
    for m in &METRICS {
        let _ = write!(all, ",{}", m.key);
    }
    all.push('\n');
    for e in evals {
        let _ = write!(
            all,
            "{},{},{},{},{:.2}",
            e.method, e.seed, e.suite, e.summary.episodes, e.wall_s
        );
        for m in &METRICS {
            let _ = write!(
                all,
                ",{}",
                (m.get)(&e.summary).map_or(String::new(), |v| format!("{v:.6}"))
            );
        }
        all.push('\n');
    }
    write_atomic(&csv.join("evaluations.csv"), all.as_bytes())?;
    let mut agg = String::from("method,suite,metric,mean,std,seeds\n");
    for (method, suite) in ix.keys() {
        for m in &METRICS {
            if let Some((a, b, n)) = stat(&ix, method, suite, m) {
                let _ = writeln!(agg, "{method},{suite},{},{a:.4},{b:.4},{n}", m.key);
            }
        }
    }
    write_atomic(&csv.join("summary.csv"), agg.as_bytes())?;
    let mut tr = String::from("method,seed,steps,wall_s,transitions\n");
    for t in trained.values() {
        let trans: Vec<String> = t
            .transitions
            .iter()
            .map(|(s, st)| format!("{st}@{s}"))
            .collect();
        let _ = writeln!(
            tr,
            "{},{},{},{:.1},{}",
            t.method,
            t.seed,
            t.steps,
            t.wall_s,
            trans.join(" ")
        );
    }
    write_atomic(&csv.join("training.csv"), tr.as_bytes())?;

    // Figures.
    let _ = writeln!(md, "## Figures\n");
    // Convergence: mean over seeds on a common grid of steps.
    let mut conv =
        String::from("method,seed,steps,success_rate,collision_rate,mean_episode_reward\n");
    let curves: Vec<(&Method, Vec<Vec<[f64; 4]>>)> = methods
        .iter()
        .filter(|m| !matches!(m.kind, Kind::Classical))
        .map(|m| {
            let cs: Vec<Vec<[f64; 4]>> = trained
                .values()
                .filter(|t| t.method == m.id)
                .map(|t| {
                    let c = read_curve(&t.metrics);
                    for r in &c {
                        let _ = writeln!(
                            conv,
                            "{},{},{},{:.4},{:.4},{:.4}",
                            m.id, t.seed, r[0], r[1], r[2], r[3]
                        );
                    }
                    c
                })
                .filter(|c| !c.is_empty())
                .collect();
            (m, cs)
        })
        .filter(|(_, cs)| !cs.is_empty())
        .collect();
    write_atomic(&csv.join("convergence.csv"), conv.as_bytes())?;
    let grid_of = |cs: &[Vec<[f64; 4]>]| -> Vec<f64> {
        let hi = cs
            .iter()
            .filter_map(|c| c.last().map(|r| r[0]))
            .fold(0.0, f64::max);
        (1..=60).map(|k| hi * k as f64 / 60.0).collect()
    };
    for (col, name, title, groups) in [
        (
            1usize,
            "success",
            "Training success rate (last 100 episodes)",
            [Group::Comparison, Group::Comparison],
        ),
        (
            1,
            "success_ablations",
            "Training success rate, ablations",
            [Group::Ablation, Group::Ablation],
        ),
    ] {
        let mut chart = LineChart::new(title)
            .x_label("agent steps")
            .y_label("success rate")
            .y_range(0.0, 1.0);
        let mut k = 0;
        for (m, cs) in &curves {
            if !(groups.contains(&m.group) || (name == "success_ablations" && m.id == "proposed")) {
                continue;
            }
            let grid = grid_of(cs);
            let mut pts = Vec::new();
            let mut sds = Vec::new();
            for &x in &grid {
                let v: Vec<f64> = cs.iter().filter_map(|c| interp(c, col, x)).collect();
                if v.is_empty() {
                    continue;
                }
                let (mu, sd, _) = mean_std(&v);
                pts.push((x, mu));
                sds.push(sd);
            }
            chart = chart.series(
                Series::new(m.label, pts)
                    .with_std(&sds)
                    .color(series_color(k)),
            );
            k += 1;
        }
        if let Some(t) = trained.values().find(|t| t.method == "proposed") {
            for (s, st) in &t.transitions {
                chart = chart.marker(*s as f64, format!("stage {st}"));
            }
        }
        let img = figure(&chart.scene(), &figs, &format!("convergence_{name}"))?;
        let _ = writeln!(md, "### {title}\n\n{img}\n");
    }
    let _ = writeln!(
        md,
        "Stage boundaries (dashed) are those of the proposed method's first seed. SAC and DDPG \
         step through the curriculum stages by the same rule; plain PPO and the no-curriculum \
         ablation train on stage 3 throughout, so their training rates are on a harder stage.\n"
    );

    // Ablation bars.
    let cats = [
        "Success",
        "Collision",
        "Rule 13",
        "Rule 14",
        "Rule 15",
        "Parallel",
        "Rule 17",
        "Rule 8",
    ];
    let keys = [
        "success_rate",
        "collision_rate",
        "rule13_overtaking_clearance_rate",
        "rule14_headon_starboard_rate",
        "rule15_crossing_yield_rate",
        "parallel_safe_distance_rate",
        "rule17_stand_on_rate",
        "rule8_early_apparent_rate",
    ];
    let mut bars =
        BarChart::new("Ablations: stage 3 (stage-isolated: own stage), mean ± std over seeds")
            .y_label("%")
            .categories(cats)
            .y_range(0.0, 100.0);
    for (k, (m, suite)) in ablation_rows.iter().enumerate() {
        let (v, e): (Vec<f64>, Vec<f64>) = keys
            .iter()
            .map(|key| stat(&ix, m.id, suite, metric(key)).map_or((f64::NAN, 0.0), |s| (s.0, s.1)))
            .unzip();
        bars = bars.group(
            BarGroup::new(m.label, v)
                .with_errors(e)
                .color(series_color(k)),
        );
    }
    let img = figure(&bars.scene(), &figs, "ablations")?;
    let _ = writeln!(md, "### Ablations\n\n{img}\n");
    let mut dist = BarChart::new("Ablations: minimum passing distance")
        .y_label("m")
        .categories(["Min. passing distance"]);
    for (k, (m, suite)) in ablation_rows.iter().enumerate() {
        let s = stat(&ix, m.id, suite, metric("min_passing_distance_m"));
        dist = dist.group(
            BarGroup::new(m.label, vec![s.map_or(f64::NAN, |s| s.0)])
                .with_errors(vec![s.map_or(0.0, |s| s.1)])
                .color(series_color(k)),
        );
    }
    let img = figure(&dist.scene(), &figs, "ablations_passing_distance")?;
    let _ = writeln!(md, "{img}\n");

    // Heatmaps across suites.
    for (key, title, scale) in [
        (
            "success_rate",
            "Success rate (%) by method and suite",
            ColorScale::Viridis,
        ),
        (
            "collision_rate",
            "Collision rate (%) by method and suite",
            ColorScale::Blues,
        ),
    ] {
        let rows: Vec<&Method> = methods
            .iter()
            .filter(|m| super::SUITES.iter().all(|s| m.suites.contains(s)))
            .collect();
        let values: Vec<Vec<f64>> = rows
            .iter()
            .map(|m| {
                super::SUITES
                    .iter()
                    .map(|s| stat(&ix, m.id, s, metric(key)).map_or(f64::NAN, |v| v.0))
                    .collect()
            })
            .collect();
        let hm = Heatmap::new(title)
            .rows(rows.iter().map(|m| m.label))
            .cols(super::SUITES)
            .values(values)
            .range(0.0, 100.0)
            .scale(scale)
            .decimals(1)
            .colorbar_label("%");
        let img = figure(&hm.scene(), &figs, &format!("heatmap_{key}"))?;
        let _ = writeln!(md, "### {title}\n\n{img}\n");
    }

    // Trajectories of the proposed method's first seed.
    if let Some(t) = trained.values().find(|t| t.method == "proposed") {
        let _ = writeln!(
            md,
            "### Trajectories (proposed method, seed {})\n\nOwn USVs solid, target ships' planned \
             paths dashed, the USVs' planned routes dotted; episodes from the evaluation stream.\n",
            t.seed
        );
        let art = Artefact::load(&t.artefact)?;
        let seed = portpilot_sim::batch::episode_seed(cfg.eval_seed ^ 0x7124_0000, 0, 0);
        // Stage 1b cycles its encounter type by episode number.
        let mut cases: Vec<(String, &str, u64)> = portpilot_sim::traffic::SCRIPTED
            .iter()
            .enumerate()
            .map(|(k, e)| (format!("stage1_{}", e.name()), "1b", k as u64))
            .collect();
        for (name, stage) in [
            ("2v2", "2a"),
            ("2v4", "2b"),
            ("4v4", "3"),
            ("6v6", "3-6v6"),
            ("12v12", "3-12v12"),
        ] {
            cases.push((format!("traffic_{name}"), stage, 0));
        }
        let mut rows = String::from("| | |\n|---|---|\n");
        let mut col = 0;
        for (name, stage, index) in cases {
            let st = portpilot_sim::stage::by_name(stage).context("stage")?;
            let mut pilot = art.pilot(st.usvs, st.usvs)?;
            let tr = trajectory::record(pilot.as_mut(), st, seed, index)?;
            let title = name.replace('_', " ");
            let img = figure(
                &trajectory::plot(&tr, &title).scene(),
                &figs,
                &format!("trajectory_{name}"),
            )?;
            let _ = write!(rows, "| {img} ");
            col += 1;
            if col % 2 == 0 {
                rows.push_str("|\n");
            }
        }
        if col % 2 == 1 {
            rows.push_str("| |\n");
        }
        let _ = writeln!(md, "{rows}");
    }

    let path = dir.join("report.md");
    write_atomic(&path, md.as_bytes())?;
    Ok(path)
}
