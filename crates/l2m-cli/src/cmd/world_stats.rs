//! `l2m world-stats`: the statistics of a scene set beside WORLD.md's
//! targets (rooms, floor area and objects per house; the share of each room
//! kind's rooms holding each goal category; deterministic pairs; train
//! against val).

use std::path::PathBuf;

use anyhow::{Context, Result};
use l2m_core::GoalCategory;
use l2m_world::sets::{DEFAULT_WORLD, Split, World};
use l2m_world::stats::{WorldStats, world_stats};

use crate::data;

/// Print a scene set's statistics (both splits, and train against val,
/// unless `--split` picks one).
#[derive(clap::Args)]
pub struct Args {
    /// One split only.
    #[arg(long, value_parser = data::parse_split)]
    split: Option<Split>,
    /// Scene folder of the split (default: datasets/scenes/<split>, or the
    /// world's generated set); only with `--split`.
    #[arg(long, requires = "split")]
    scenes: Option<PathBuf>,
    /// Which world's set, when generated or counted.
    #[arg(long, value_parser = data::parse_world, default_value_t = DEFAULT_WORLD)]
    world: World,
    /// Also write the statistics as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn line(name: &str, st: &WorldStats) -> String {
    format!(
        "| {name} | {} | {:.2} ({}-{}) | {:.1} ({:.0}-{:.0}) | {:.1} ({}-{}) | {:.0} % | {:.0} % | {} |",
        st.houses,
        st.rooms.mean,
        st.rooms.min,
        st.rooms.max,
        st.area_m2.mean,
        st.area_m2.min,
        st.area_m2.max,
        st.objects.mean,
        st.objects.min,
        st.objects.max,
        100.0 * st.hallway_share,
        100.0 * st.non_rect_room_share,
        st.deterministic.len(),
    )
}

fn presence_table(st: &WorldStats) -> String {
    let mut s = String::from("| room kind (rooms) |");
    for c in GoalCategory::ALL {
        s.push_str(&format!(" {} |", c.semantic().name()));
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(GoalCategory::ALL.len()));
    s.push('\n');
    for (kind, m) in &st.presence {
        let n = st.rooms_per_kind.get(kind).copied().unwrap_or(0);
        s.push_str(&format!("| {kind:?} ({n}) |"));
        for c in GoalCategory::ALL {
            let v = m.get(&c).map(|x| 100.0 * x.share).unwrap_or(0.0);
            let mark = if l2m_world::stats::defining(*kind).contains(&c) {
                "*"
            } else {
                ""
            };
            s.push_str(&format!(" {v:.0}{mark} |"));
        }
        s.push('\n');
    }
    s
}

fn within(a: f32, b: f32, rel: f32) -> bool {
    (a - b).abs() <= rel * a.max(b)
}

impl Args {
    pub fn run(self) -> Result<()> {
        let splits: Vec<Split> = match self.split {
            Some(s) => vec![s],
            None => Split::ALL.to_vec(),
        };
        let mut all = Vec::new();
        for &split in &splits {
            let scenes = data::load_world_scenes(self.world, split, self.scenes.as_deref())?;
            all.push((split, world_stats(&scenes)));
        }
        println!(
            "| split | houses | rooms, hallway excluded | interior floor area, m² | objects | with a hallway | rooms not rectangles | deterministic pairs |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for (split, st) in &all {
            println!("{}", line(split.name(), st));
        }
        for (split, st) in &all {
            println!(
                "\n{split}: share of each room kind's rooms holding each goal category, % (* defining)\n"
            );
            print!("{}", presence_table(st));
            let det: Vec<String> = st
                .deterministic
                .iter()
                .map(|(k, c)| format!("({k:?}, {})", c.semantic().name()))
                .collect();
            println!(
                "\ndeterministic (kind, category) pairs beyond the defining objects: {}",
                if det.is_empty() {
                    "none".to_string()
                } else {
                    det.join(", ")
                }
            );
            let atyp: Vec<String> = st
                .atypical
                .iter()
                .map(|(c, n)| format!("{} {n}", c.semantic().name()))
                .collect();
            println!(
                "rooms holding a category outside its usual kinds: {}",
                atyp.join(", ")
            );
        }
        if let [(_, tr), (_, va)] = all.as_slice() {
            println!(
                "\ntrain against val (means): rooms {:.2} / {:.2} ({}), area {:.1} / {:.1} ({}), objects {:.1} / {:.1} ({}) — within 10 %: {}",
                tr.rooms.mean,
                va.rooms.mean,
                pct(tr.rooms.mean, va.rooms.mean),
                tr.area_m2.mean,
                va.area_m2.mean,
                pct(tr.area_m2.mean, va.area_m2.mean),
                tr.objects.mean,
                va.objects.mean,
                pct(tr.objects.mean, va.objects.mean),
                within(tr.rooms.mean, va.rooms.mean, 0.1)
                    && within(tr.area_m2.mean, va.area_m2.mean, 0.1)
                    && within(tr.objects.mean, va.objects.mean, 0.1)
            );
        }
        if let Some(path) = &self.json {
            let v: serde_json::Map<String, serde_json::Value> = all
                .iter()
                .map(|(s, st)| Ok((s.name().to_string(), serde_json::to_value(st)?)))
                .collect::<Result<_, serde_json::Error>>()?;
            let mut doc = serde_json::Map::new();
            doc.insert("world".into(), self.world.name().into());
            doc.insert("splits".into(), serde_json::Value::Object(v));
            let text = serde_json::to_string_pretty(&doc)?;
            l2m_core::fsio::write_atomic(path, text.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }
}

fn pct(a: f32, b: f32) -> String {
    format!("{:+.1} %", 100.0 * (b - a) / a.max(1e-6))
}
