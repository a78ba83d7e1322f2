//! `l2m classes`: print the class tables.

use l2m_core::classes::{GoalCategory, METRIC_CLASSES, OccupancyClass, SemanticClass};

/// Print the class vocabularies (occupancy, semantic, goal, metric).
#[derive(clap::Args)]
pub struct Args {
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

impl Args {
    pub fn run(self) -> anyhow::Result<()> {
        let occ: Vec<_> = OccupancyClass::ALL.iter().map(|c| c.name()).collect();
        let sem: Vec<_> = SemanticClass::ALL.iter().map(|c| c.name()).collect();
        let goals: Vec<_> = GoalCategory::ALL
            .iter()
            .map(|g| (g.name(), g.semantic().index()))
            .collect();
        let metric: Vec<_> = METRIC_CLASSES.iter().map(|c| c.index()).collect();
        if self.json {
            let v = serde_json::json!({"occupancy": occ, "semantic": sem, "goals": goals, "metric_classes": metric});
            println!("{}", serde_json::to_string_pretty(&v)?);
        } else {
            println!("occupancy: {occ:?}");
            for (i, s) in sem.iter().enumerate() {
                println!("{i:2} {s}");
            }
            println!("goals: {goals:?}");
            println!("metric classes: {metric:?}");
        }
        Ok(())
    }
}
