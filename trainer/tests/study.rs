//! The study pipeline at toy budgets (`--quick`): every method trains and is evaluated,
//! every report artefact is written, and a study interrupted part-way continues without
//! redoing what it finished.

use portpilot_trainer::study::{SUITES, Study, StudyConfig, methods};
use std::path::{Path, PathBuf};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("portpilot-study-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn png_ok(p: &Path) -> bool {
    std::fs::read(p).is_ok_and(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
}

fn svg_ok(p: &Path) -> bool {
    std::fs::read_to_string(p).is_ok_and(|s| s.contains("<svg") && s.trim_end().ends_with("</svg>"))
}

fn mtime(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).and_then(|m| m.modified()).unwrap()
}

#[test]
fn quick_study_writes_every_artefact_and_resumes_without_redoing_work() {
    let dir = out_dir("quick");
    let cfg = StudyConfig::quick();
    let ms = methods(&cfg).unwrap();
    assert!(ms.len() >= 11, "every method and ablation is in the study");
    let report = Study::open(&dir, cfg.clone(), false)
        .unwrap()
        .run(false)
        .unwrap();

    // The report and its tables.
    let md = std::fs::read_to_string(&report).unwrap();
    for heading in [
        "## Algorithm comparison",
        "### Stage 1",
        "### Stage 2",
        "### Stage 3",
        "## Generalisation",
        "## Ablations",
        "## Compute",
        "## Figures",
    ] {
        assert!(md.contains(heading), "report lacks {heading}");
    }
    for m in &ms {
        assert!(md.contains(m.label), "report lacks {}", m.label);
    }
    assert!(
        md.contains("(96.2 ± 2.1)"),
        "the paper's numbers stand beside ours"
    );

    // Every evaluation of every method and seed, in the CSV.
    let csv = std::fs::read_to_string(dir.join("csv/evaluations.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    let want: usize = ms
        .iter()
        .map(|m| m.suites.len() * if m.id == "vo" { 1 } else { cfg.seeds.len() })
        .sum();
    assert_eq!(rows, want);
    for f in ["summary.csv", "training.csv", "convergence.csv"] {
        let t = std::fs::read_to_string(dir.join("csv").join(f)).unwrap();
        assert!(t.lines().count() > 1, "{f} has rows");
    }
    let conv = std::fs::read_to_string(dir.join("csv/convergence.csv")).unwrap();
    for id in ["proposed", "ppo", "sac", "ddpg", "individual"] {
        assert!(
            conv.lines().any(|l| l.starts_with(&format!("{id},"))),
            "{id} curve"
        );
    }

    // Every figure, as PNG and SVG.
    let figs = dir.join("figures");
    let mut stems = vec![
        "convergence_success".to_string(),
        "convergence_success_ablations".into(),
        "ablations".into(),
        "ablations_passing_distance".into(),
        "heatmap_success_rate".into(),
        "heatmap_collision_rate".into(),
    ];
    for e in [
        "head_on",
        "crossing_give_way",
        "crossing_stand_on",
        "overtaking",
        "parallel",
    ] {
        stems.push(format!("trajectory_stage1_{e}"));
    }
    for t in ["2v2", "2v4", "4v4", "6v6", "12v12"] {
        stems.push(format!("trajectory_traffic_{t}"));
    }
    for s in &stems {
        assert!(png_ok(&figs.join(format!("{s}.png"))), "{s}.png");
        assert!(svg_ok(&figs.join(format!("{s}.svg"))), "{s}.svg");
        assert!(md.contains(&format!("figures/{s}.png")), "report shows {s}");
    }
    assert_eq!(SUITES.len(), 8);

    // Resumption: a finished study redoes nothing.
    let run_rec = dir.join("runs/proposed/seed1/study-run.json");
    let eval_rec = dir.join("evals/sac/seed2/3.json");
    let (t_run, t_eval) = (mtime(&run_rec), mtime(&eval_rec));
    // An interrupted one redoes only what is missing: drop one evaluation and one
    // baseline run.
    let lost_eval = dir.join("evals/ddpg/seed1/2.json");
    std::fs::remove_file(&lost_eval).unwrap();
    std::fs::remove_dir_all(dir.join("runs/ppo/seed2")).unwrap();
    Study::open(&dir, cfg.clone(), false)
        .unwrap()
        .run(false)
        .unwrap();
    assert_eq!(mtime(&run_rec), t_run, "a finished run is not redone");
    assert_eq!(
        mtime(&eval_rec),
        t_eval,
        "a finished evaluation is not redone"
    );
    assert!(lost_eval.is_file(), "the missing evaluation is redone");
    assert!(
        dir.join("runs/ppo/seed2/study-run.json").is_file(),
        "the missing run is redone"
    );

    // The report alone, from what is finished, runs nothing.
    let t_report = mtime(&report);
    std::fs::remove_file(&lost_eval).unwrap();
    Study::open(&dir, cfg.clone(), false)
        .unwrap()
        .run(true)
        .unwrap();
    assert!(!lost_eval.is_file(), "report-only runs nothing");
    assert!(mtime(&report) >= t_report);

    // Another budget in the same directory is refused.
    let other = StudyConfig {
        total_steps: cfg.total_steps * 2,
        ..cfg.clone()
    };
    assert!(Study::open(&dir, other, false).is_err());
    // So is a study whose file lacks a field this version has: it was run without that
    // setting, whatever today's default for it is.
    let path = dir.join("study.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let dropped = v["resolved"]["proposed"]["reward"]
        .as_object_mut()
        .and_then(|r| r.remove("d_min"));
    assert!(dropped.is_some(), "{text}");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    assert!(Study::open(&dir, cfg.clone(), false).is_err());
    std::fs::write(&path, text).unwrap();
    let study = Study::open(&dir, cfg.clone(), false).unwrap();

    // The archive: small, without checkpoints or other methods' policies, and a moved
    // copy of it is a finished study that rewrites the same tables and trains nothing.
    study.run(false).unwrap(); // redoes the evaluation dropped above
    assert!(lost_eval.is_file());
    let archive = out_dir("archive");
    let copied = study.archive(&archive).unwrap();
    assert!(copied > want, "{copied} files");
    assert!(!archive.join("runs/proposed/seed1/checkpoints").exists());
    assert!(!archive.join("runs/sac/seed1/actor.ppma").exists());
    assert!(archive.join("runs/sac/seed1/metrics.csv").is_file());
    assert!(
        archive
            .join("runs/proposed/seed1/policy.safetensors")
            .is_file()
    );
    let moved = out_dir("moved");
    std::fs::rename(&archive, &moved).unwrap();
    let resumed = Study::open(&moved, cfg, false).unwrap();
    resumed.run(false).unwrap();
    for f in [
        "evaluations.csv",
        "summary.csv",
        "training.csv",
        "convergence.csv",
    ] {
        assert_eq!(
            std::fs::read_to_string(moved.join("csv").join(f)).unwrap(),
            std::fs::read_to_string(dir.join("csv").join(f)).unwrap(),
            "{f} from the archive"
        );
    }
    assert!(
        !moved.join("runs/sac/seed1/actor.ppma").exists(),
        "nothing is retrained from the archive"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&moved);
}
