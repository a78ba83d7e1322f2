//! Map-quality metrics (reference section 9.4): confusion matrices over
//! cells, per-class accuracy (recall), IoU and F1 with `eps = 1e-10`,
//! overall pixel accuracy, and the means over the 9 metric classes
//! (semantic) and the 3 occupancy classes.

use l2m_core::classes::{METRIC_CLASSES, NUM_OCCUPANCY, NUM_SEMANTIC};
use l2m_core::{OccupancyClass, SemanticClass};
use serde::{Deserialize, Serialize};

/// The reference's epsilon in the per-class scores.
pub const EPS: f64 = 1e-10;

/// Errors of the map metrics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapEvalError {
    /// Truth and prediction differ in length.
    #[error("map metrics: truth has {truth} cells but prediction has {pred}")]
    Length {
        /// Truth cells.
        truth: usize,
        /// Predicted cells.
        pred: usize,
    },
    /// A label is not below the class count.
    #[error("map metrics: {which} label {label} at cell {cell} is not below the {classes} classes")]
    Label {
        /// `truth` or `prediction`.
        which: &'static str,
        /// The label.
        label: usize,
        /// Cell index.
        cell: usize,
        /// Classes of the matrix.
        classes: usize,
    },
    /// A probability map's length is not a multiple of its channel count.
    #[error("map metrics: {len} probabilities are not {channels} channels of equal size")]
    Channels {
        /// Values.
        len: usize,
        /// Channels.
        channels: usize,
    },
    /// Two matrices of different sizes were merged.
    #[error("map metrics: cannot merge a {a}-class matrix with a {b}-class one")]
    Merge {
        /// This matrix's classes.
        a: usize,
        /// The other's.
        b: usize,
    },
}

/// A confusion matrix `M[true, pred]` of cell counts.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// Number of classes.
    pub classes: usize,
    /// Row-major counts, `classes x classes`.
    pub counts: Vec<u64>,
}

/// Per-class scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassScores {
    /// Class index.
    pub class: usize,
    /// Class name (the reference name for 27- and 3-class matrices, else the index).
    pub name: String,
    /// `M[k,k] / (R_k + eps)` (recall).
    pub accuracy: f64,
    /// `M[k,k] / (R_k + C_k - M[k,k] + eps)`.
    pub iou: f64,
    /// `2 M[k,k] / (R_k + C_k + eps)`.
    pub f1: f64,
}

/// Means of the per-class scores over a class set, plus overall accuracy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapScores {
    /// The per-class scores of the classes averaged.
    pub per_class: Vec<ClassScores>,
    /// Mean per-class accuracy (recall), "mAcc".
    pub mean_accuracy: f64,
    /// Mean IoU.
    pub mean_iou: f64,
    /// Mean F1.
    pub mean_f1: f64,
    /// Overall pixel accuracy `trace(M) / sum(M)` (the occupancy "Acc", Q17).
    pub pixel_accuracy: f64,
}

impl ConfusionMatrix {
    /// An empty matrix.
    pub fn new(classes: usize) -> Self {
        Self {
            classes,
            counts: vec![0; classes * classes],
        }
    }

    /// The 27-class semantic matrix.
    pub fn semantic() -> Self {
        Self::new(NUM_SEMANTIC)
    }

    /// The 3-class occupancy matrix.
    pub fn occupancy() -> Self {
        Self::new(NUM_OCCUPANCY)
    }

    /// Count at `(truth, pred)`.
    pub fn get(&self, truth: usize, pred: usize) -> u64 {
        self.counts[truth * self.classes + pred]
    }

    /// Adds one cell.
    pub fn add(&mut self, truth: usize, pred: usize) {
        self.counts[truth * self.classes + pred] += 1;
    }

    /// Adds every cell of a pair of label maps (any shape, same length).
    pub fn accumulate(&mut self, truth: &[u8], pred: &[u8]) -> Result<(), MapEvalError> {
        if truth.len() != pred.len() {
            return Err(MapEvalError::Length {
                truth: truth.len(),
                pred: pred.len(),
            });
        }
        for (cell, (&t, &p)) in truth.iter().zip(pred).enumerate() {
            for (which, label) in [("truth", t), ("prediction", p)] {
                if label as usize >= self.classes {
                    return Err(MapEvalError::Label {
                        which,
                        label: label as usize,
                        cell,
                        classes: self.classes,
                    });
                }
            }
            self.add(t as usize, p as usize);
        }
        Ok(())
    }

    /// Adds another matrix's counts.
    pub fn merge(&mut self, other: &ConfusionMatrix) -> Result<(), MapEvalError> {
        if other.classes != self.classes {
            return Err(MapEvalError::Merge {
                a: self.classes,
                b: other.classes,
            });
        }
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        Ok(())
    }

    /// Row sum `R_k` (cells of true class k).
    pub fn row_sum(&self, k: usize) -> u64 {
        (0..self.classes).map(|j| self.get(k, j)).sum()
    }

    /// Column sum `C_k` (cells predicted as k).
    pub fn col_sum(&self, k: usize) -> u64 {
        (0..self.classes).map(|i| self.get(i, k)).sum()
    }

    /// Total cells.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The scores of class `k`.
    pub fn class_scores(&self, k: usize) -> ClassScores {
        let tp = self.get(k, k) as f64;
        let r = self.row_sum(k) as f64;
        let c = self.col_sum(k) as f64;
        let name = match self.classes {
            NUM_SEMANTIC => SemanticClass::from_index(k).map(|c| c.name().to_string()),
            NUM_OCCUPANCY => OccupancyClass::ALL.get(k).map(|c| c.name().to_string()),
            _ => None,
        }
        .unwrap_or_else(|| k.to_string());
        ClassScores {
            class: k,
            name,
            accuracy: tp / (r + EPS),
            iou: iou(tp, r, c),
            f1: 2.0 * tp / (r + c + EPS),
        }
    }

    /// Overall pixel accuracy `trace(M) / sum(M)` (0 for an empty matrix).
    pub fn pixel_accuracy(&self) -> f64 {
        let total = self.total();
        if total == 0 {
            return 0.0;
        }
        let trace: u64 = (0..self.classes).map(|k| self.get(k, k)).sum();
        trace as f64 / total as f64
    }

    /// Scores averaged over `classes` (plain means).
    pub fn scores_over(&self, classes: &[usize]) -> MapScores {
        let per_class: Vec<ClassScores> = classes.iter().map(|&k| self.class_scores(k)).collect();
        let n = per_class.len().max(1) as f64;
        MapScores {
            mean_accuracy: per_class.iter().map(|s| s.accuracy).sum::<f64>() / n,
            mean_iou: per_class.iter().map(|s| s.iou).sum::<f64>() / n,
            mean_f1: per_class.iter().map(|s| s.f1).sum::<f64>() / n,
            pixel_accuracy: self.pixel_accuracy(),
            per_class,
        }
    }

    /// The semantic summary: the 9 metric classes of the 27-class matrix.
    pub fn semantic_scores(&self) -> MapScores {
        let classes: Vec<usize> = METRIC_CLASSES.iter().map(|c| c.index()).collect();
        self.scores_over(&classes)
    }

    /// The occupancy summary: the 3 occupancy classes.
    pub fn occupancy_scores(&self) -> MapScores {
        self.scores_over(&[0, 1, 2])
    }
}

/// The IoU of a class from its true positives `tp`, its row sum `truth`
/// (cells of the class) and its column sum `predicted` (cells predicted as
/// it): `tp / (truth + predicted - tp)`, 0 for a class nowhere.
pub fn iou(tp: f64, truth: f64, predicted: f64) -> f64 {
    tp / (truth + predicted - tp + EPS)
}

/// Per-cell argmax labels of a channel-major probability map (`C x N`),
/// taking the first maximum (as `torch.argmax` does on ties).
pub fn argmax_labels(probs: &[f32], channels: usize) -> Result<Vec<u8>, MapEvalError> {
    if channels == 0 || channels > 256 || !probs.len().is_multiple_of(channels) {
        return Err(MapEvalError::Channels {
            len: probs.len(),
            channels,
        });
    }
    Ok(l2m_core::image::channel_argmax(probs, channels))
}
