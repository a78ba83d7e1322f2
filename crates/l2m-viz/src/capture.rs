//! From a live agent's [`StepFrame`] to the named map
//! arrays and step extras of [`crate::frame`]. Called only when something
//! listens (a rerun recording or an episode recording's snapshot).

use l2m_core::StepFrame;
use l2m_core::classes::NUM_SEMANTIC;
use l2m_record::Array;

use crate::frame::{MapSet, StepExtra, maps};

fn put(out: &mut MapSet, name: &str, shape: Vec<usize>, data: Vec<f32>) {
    let a = Array::new(shape, data).expect("the capture builds consistent shapes");
    out.insert(name.to_string(), a);
}

/// Per-cell argmax over the `c` planes of `layer` (channel-major), as f32
/// class indices (first maximum on ties).
pub fn argmax_planes(layer: &[f32], c: usize) -> Vec<f32> {
    assert!(
        c > 0 && layer.len().is_multiple_of(c),
        "a layer of {} values has no {c} planes",
        layer.len()
    );
    l2m_core::image::channel_argmax(layer, c)
        .into_iter()
        .map(f32::from)
        .collect()
}

/// Mean entropy (nats) of the `c`-class distribution over the cells where
/// `mask` is true; `None` when no cell is.
pub fn mean_entropy(layer: &[f32], c: usize, mask: &[bool]) -> Option<f32> {
    let plane = mask.len();
    assert_eq!(layer.len(), c * plane, "layer and mask sizes differ");
    let mut sum = 0.0f64;
    let mut n = 0usize;
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let mut h = 0.0f64;
        for k in 0..c {
            let p = f64::from(layer[k * plane + i]);
            if p > 0.0 {
                h -= p * p.ln();
            }
        }
        sum += h;
        n += 1;
    }
    (n > 0).then(|| (sum / n as f64) as f32)
}

/// Fills `out` with the maps of the frame (see [`maps`]); the ego crops
/// and the segmentation only where the semantic source produced them, the
/// target uncertainty only when the map has variance.
pub fn capture_maps(frame: &StepFrame<'_>, out: &mut MapSet) {
    out.clear();
    let map = &frame.map;
    let n = map.size;
    let plane = n * n;
    put(
        out,
        maps::GLOBAL_SEMANTIC,
        vec![1, n, n],
        argmax_planes(map.semantic, NUM_SEMANTIC),
    );
    put(
        out,
        maps::GLOBAL_OCCUPANCY,
        vec![1, n, n],
        argmax_planes(map.occupancy, map.occupancy.len() / plane),
    );
    put(
        out,
        maps::TARGET_PROBABILITY,
        vec![1, n, n],
        frame.target_probability().to_vec(),
    );
    put(
        out,
        maps::EXPLORED,
        vec![1, n, n],
        map.explored
            .iter()
            .map(|&e| if e { 1.0 } else { 0.0 })
            .collect(),
    );
    if let Some(o) = &frame.ego {
        let g = o.grid.size;
        if let Some(u) = frame.target_uncertainty() {
            put(out, maps::TARGET_UNCERTAINTY, vec![1, n, n], u.to_vec());
        }
        if let Some(p) = o.occupancy_input {
            put(out, maps::EGO_OCCUPANCY_INPUT, vec![3, g, g], p.to_vec());
        }
        if let Some(p) = o.predicted_occupancy {
            put(out, maps::EGO_OCCUPANCY, vec![3, g, g], p.to_vec());
        }
        put(
            out,
            maps::EGO_SEMANTIC,
            vec![NUM_SEMANTIC, g, g],
            o.semantic_mean.to_vec(),
        );
        if let Some(l) = o.segmentation {
            put(
                out,
                maps::SEGMENTATION,
                vec![1, l.height, l.width],
                l.data.iter().map(|&v| f32::from(v)).collect(),
            );
        }
    }
}

/// The step extras of the frame; `distance_to_goal` comes from the
/// episode's oracle, if the caller has one.
pub fn step_extra(frame: &StepFrame<'_>, distance_to_goal: Option<f32>) -> StepExtra {
    StepExtra {
        agent_cell: frame.agent_cell.map(|(r, c)| [r, c]),
        path: frame.path.iter().map(|&(r, c)| [r, c]).collect(),
        distance_to_goal,
        map_entropy: mean_entropy(frame.map.semantic, NUM_SEMANTIC, frame.map.explored),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_picks_the_largest_plane() {
        // 3 planes of 2 cells.
        let layer = [0.2, 0.1, 0.5, 0.3, 0.3, 0.6];
        assert_eq!(argmax_planes(&layer, 3), vec![1.0, 2.0]);
    }

    #[test]
    fn entropy_of_uniform_and_certain_cells() {
        // Cell 0 uniform over 2 classes (ln 2), cell 1 certain (0), cell 2 masked out.
        let layer = [0.5, 1.0, 0.5, 0.5, 0.0, 0.5];
        let h = mean_entropy(&layer, 2, &[true, true, false]).unwrap();
        assert!((h - std::f32::consts::LN_2 / 2.0).abs() < 1e-6, "{h}");
        assert_eq!(mean_entropy(&layer, 2, &[false; 3]), None);
    }
}
