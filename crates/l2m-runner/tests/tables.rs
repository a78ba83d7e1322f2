//! Summaries, standard errors, Markdown tables, JSON Lines and map metrics
//! against hand-computed values.

use l2m_core::GoalCategory;
use l2m_core::classes::SemanticClass;
use l2m_runner::metrics::efficiency;
use l2m_runner::summary::{fmt_metres, fmt_percent};
use l2m_runner::{
    ConfusionMatrix, EpisodeRecord, MapEvalError, SuccessRule, argmax_labels, comparison_table,
    mean_se, read_jsonl, soft_spl, spl, summarize, summary_markdown, write_jsonl,
};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn rec(
    id: &str,
    cat: GoalCategory,
    diff: &str,
    stop: bool,
    dts: f64,
    d0: f64,
    l: f64,
) -> EpisodeRecord {
    EpisodeRecord::from_episode(
        id,
        cat,
        diff,
        &SuccessRule::HABITAT,
        0.1,
        stop,
        dts,
        d0,
        l,
        10,
        0,
    )
}

#[test]
fn spl_and_soft_spl_formulas_by_hand() {
    assert!(close(spl(true, 2.0, 4.0), 0.5));
    assert!(close(spl(true, 2.0, 1.0), 1.0), "L below d0 counts as d0");
    assert_eq!(spl(false, 2.0, 2.0), 0.0);
    assert!(close(soft_spl(0.5, 2.0, 3.0), 0.75 * 2.0 / 3.0));
    assert!(close(soft_spl(3.0, 2.0, 3.0), 0.0));
    // Degenerate d0 = 0: starting on the goal and staying is perfect.
    assert!(close(efficiency(0.0, 0.0), 1.0));
    assert!(close(spl(true, 0.0, 0.0), 1.0) && close(soft_spl(0.0, 0.0, 0.0), 1.0));
}

#[test]
fn standard_errors_by_hand() {
    // [1, 0, 0, 1]: mean 0.5, sample variance 1/3, SE sqrt(1/3 / 4) = 0.288675.
    let s = mean_se(&[1.0, 0.0, 0.0, 1.0]);
    assert!(close(s.mean, 0.5));
    assert!((s.se - 0.288_675_134_6).abs() < 1e-9, "{}", s.se);
    // [2, 4, 9]: mean 5, sample variance ((9 + 1 + 16) / 2) = 13, SE sqrt(13/3).
    let s = mean_se(&[2.0, 4.0, 9.0]);
    assert!(close(s.mean, 5.0) && close(s.se, (13.0f64 / 3.0).sqrt()));
    assert_eq!(mean_se(&[7.0]).se, 0.0);
    assert_eq!(mean_se(&[]).n, 0);
}

fn records() -> Vec<EpisodeRecord> {
    vec![
        // chair, easy: success with L = d0; failure stopping 1 m short.
        rec("a", GoalCategory::Chair, "easy", true, 0.0, 2.0, 2.0),
        rec("b", GoalCategory::Chair, "easy", true, 1.0, 2.0, 1.0),
        // bed, hard: success with L = 2 d0; timeout 4 m away.
        rec("c", GoalCategory::Bed, "hard", true, 0.05, 1.0, 2.0),
        rec("d", GoalCategory::Bed, "hard", false, 4.0, 2.0, 6.0),
    ]
}

#[test]
fn summary_groups_by_category_and_difficulty_with_macro_mean() {
    let rs = records();
    assert!(rs[0].success && !rs[1].success && rs[2].success && !rs[3].success);
    assert!(close(rs[2].spl, 0.5) && close(rs[2].soft_spl, 0.95 * 0.5));
    assert!(close(rs[1].soft_spl, 0.5));
    let s = summarize(&rs);
    assert_eq!(s.overall.episodes, 4);
    assert!(close(s.overall.success.mean, 0.5));
    assert!((s.overall.success.se - 0.288_675_134_6).abs() < 1e-9);
    // SPL values [1, 0, 0.5, 0]: mean 0.375.
    assert!(close(s.overall.spl.mean, 0.375));
    // DTS [0, 1, 0.05, 4]: mean 1.2625.
    assert!(close(s.overall.dts.mean, 1.2625));
    let chair = &s.by_category["chair"];
    let bed = &s.by_category["bed"];
    assert_eq!((chair.episodes, bed.episodes), (2, 2));
    assert!(close(chair.spl.mean, 0.5) && close(bed.spl.mean, 0.25));
    // Soft SPL: chair [1, 0.5] -> 0.75; bed [0.475, 0] -> 0.2375; macro 0.49375.
    assert!(close(
        s.macro_over_categories.soft_spl,
        (0.75 + 0.2375) / 2.0
    ));
    assert_eq!(s.by_difficulty["easy"].episodes, 2);
    assert!(close(s.by_difficulty["hard"].dts.mean, 2.025));
}

#[test]
fn macro_mean_differs_from_the_episode_mean_with_unequal_categories() {
    let mut rs = records();
    rs.push(rec("e", GoalCategory::Chair, "easy", true, 0.0, 1.0, 1.0));
    let s = summarize(&rs);
    // Episodes: success [1, 0, 1, 0, 1] -> 0.6; categories: chair 2/3, bed 1/2 -> 7/12.
    assert!(close(s.overall.success.mean, 0.6));
    assert!(close(s.macro_over_categories.success, 7.0 / 12.0));
}

#[test]
fn markdown_table_in_the_paper_layout() {
    let s = summarize(&records());
    assert_eq!(fmt_percent(&s.overall.success), "50.0 ± 28.9");
    assert_eq!(
        fmt_metres(&s.overall.dts),
        format!("1.262 ± {:.3}", s.overall.dts.se)
    );
    let t = comparison_table(&[("Frontier", &s.overall)]);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(
        lines[0],
        "| Method | SPL (%) | Soft SPL (%) | Success (%) | DTS (m) |"
    );
    assert!(lines[2].starts_with("| Frontier | 37.5 ± "), "{}", lines[2]);
    assert!(lines[2].contains("| 50.0 ± 28.9 |"));
    let md = summary_markdown("Frontier", &s);
    assert!(
        md.contains("### Per category")
            && md.contains("| bed (2) |")
            && md.contains("| chair (2) |")
    );
    assert!(md.contains("| hard (2) |") && md.contains("macro mean over 2 categories"));
}

#[test]
fn jsonl_round_trip_with_the_record_fields() {
    let dir = std::env::temp_dir().join(format!("l2m-runner-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("episodes.jsonl");
    let mut rs = records();
    rs[0].warnings.push("d0 mismatch".into());
    write_jsonl(&path, &rs).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), 4);
    let first: serde_json::Value = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
    let keys: Vec<&str> = first
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    for k in [
        "id",
        "category",
        "difficulty",
        "success",
        "spl",
        "soft_spl",
        "dts",
        "d0",
        "path_length",
        "steps",
        "collisions",
        "stop_called",
    ] {
        assert!(keys.contains(&k), "missing {k} in {keys:?}");
    }
    assert!(!keys.contains(&"warnings"), "empty warnings are omitted");
    assert_eq!(first["category"], "chair");
    assert_eq!(read_jsonl(&path).unwrap(), rs);
    std::fs::write(&path, "{\"id\": 3}\n").unwrap();
    let err = read_jsonl(&path).unwrap_err().to_string();
    assert!(err.contains("episodes.jsonl:1"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn confusion_iou_f1_by_hand_on_a_two_class_example() {
    // truth [0 0 1 1 1], pred [0 1 1 1 0] -> M = [[1, 1], [1, 2]].
    let mut m = ConfusionMatrix::new(2);
    m.accumulate(&[0, 0, 1, 1, 1], &[0, 1, 1, 1, 0]).unwrap();
    assert_eq!(m.counts, vec![1, 1, 1, 2]);
    let c0 = m.class_scores(0);
    let c1 = m.class_scores(1);
    assert!((c0.accuracy - 0.5).abs() < 1e-9 && (c1.accuracy - 2.0 / 3.0).abs() < 1e-9);
    assert!((c0.iou - 1.0 / 3.0).abs() < 1e-9 && (c1.iou - 0.5).abs() < 1e-9);
    assert!((c0.f1 - 0.5).abs() < 1e-9 && (c1.f1 - 2.0 / 3.0).abs() < 1e-9);
    assert!((m.pixel_accuracy() - 0.6).abs() < 1e-12);
    let s = m.scores_over(&[0, 1]);
    assert!((s.mean_iou - (1.0 / 3.0 + 0.5) / 2.0).abs() < 1e-9);
    // A class never present scores 0, not NaN (eps).
    let mut m3 = ConfusionMatrix::occupancy();
    m3.accumulate(&[0, 2], &[0, 2]).unwrap();
    let s = m3.occupancy_scores();
    assert_eq!(s.per_class[1].iou, 0.0);
    assert!((s.mean_iou - 2.0 / 3.0).abs() < 1e-9 && s.pixel_accuracy == 1.0);
}

#[test]
fn semantic_means_are_over_the_nine_metric_classes() {
    let mut m = ConfusionMatrix::semantic();
    let chair = SemanticClass::Chair.index() as u8;
    let sink = SemanticClass::Sink.index() as u8;
    // Chairs perfectly found; sinks (not a metric class) confused with chairs.
    m.accumulate(&[chair, chair, sink], &[chair, chair, chair])
        .unwrap();
    let s = m.semantic_scores();
    assert_eq!(s.per_class.len(), 9);
    let names: Vec<&str> = s.per_class.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "void",
            "chair",
            "table",
            "cushion",
            "sofa",
            "bed",
            "counter",
            "structure",
            "free-space"
        ]
    );
    // Chair: tp 2, R 2, C 3: IoU 2/3, F1 4/5, recall 1; the 8 others 0.
    assert!((s.mean_iou - (2.0 / 3.0) / 9.0).abs() < 1e-9);
    assert!((s.mean_f1 - 0.8 / 9.0).abs() < 1e-9);
    assert!((s.mean_accuracy - 1.0 / 9.0).abs() < 1e-9);
    let mut other = ConfusionMatrix::semantic();
    other.merge(&m).unwrap();
    assert_eq!(other, m);
    assert!(matches!(
        m.accumulate(&[30], &[0]),
        Err(MapEvalError::Label {
            which: "truth",
            label: 30,
            ..
        })
    ));
    assert!(matches!(
        m.accumulate(&[1, 2], &[1]),
        Err(MapEvalError::Length { .. })
    ));
    assert!(m.merge(&ConfusionMatrix::occupancy()).is_err());
}

#[test]
fn argmax_labels_take_the_first_maximum() {
    // 3 channels x 4 cells, channel-major.
    let probs = [
        0.2, 0.5, 0.1, 0.4, // class 0
        0.7, 0.5, 0.1, 0.3, // class 1
        0.1, 0.0, 0.8, 0.3, // class 2
    ];
    assert_eq!(argmax_labels(&probs, 3).unwrap(), vec![1, 0, 2, 0]);
    assert!(matches!(
        argmax_labels(&probs, 5),
        Err(MapEvalError::Channels { .. })
    ));
}
