//! Figure strips like the paper's qualitative figures, from an episode
//! recording: one PNG per episode, one column per chosen snapshot step and
//! four rows: the RGB view, the egocentric semantic prediction (agent at the
//! centre, facing up), the global semantic prediction (unexplored cells
//! dimmed) and the target class's uncertainty (its probability when the map
//! has no variance), the last two with the trajectory (orange), the agent
//! (red, with its heading), the long-term goal (green) and, when recorded,
//! the ground-truth goal view points (cyan).

use std::path::{Path, PathBuf};

use l2m_core::classes::SEMANTIC_PALETTE;
use l2m_core::image::RgbImage;
use l2m_record::Array;

use crate::canvas::Pixels;
use crate::error::{Result, VizError};
use crate::frame::{EpisodeHeader, MapSet, maps};
use crate::recorder::labels_of;
use crate::replay::{extra_of, header_of, open};

/// Layout of a strip.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StripOptions {
    /// At most this many columns (snapshot steps, evenly spaced, the first
    /// and the last included).
    pub columns: usize,
    /// Side of one tile, pixels.
    pub tile: usize,
}

impl Default for StripOptions {
    fn default() -> Self {
        Self {
            columns: 6,
            tile: 192,
        }
    }
}

/// The rows of a strip, top to bottom.
pub const ROWS: [&str; 4] = [
    "RGB",
    "egocentric prediction",
    "global prediction",
    "target uncertainty",
];

const PAD: usize = 4;
const AGENT: [u8; 3] = [230, 30, 30];
const GOAL: [u8; 3] = [20, 200, 20];
const TRAJECTORY: [u8; 3] = [255, 140, 0];
const VIEW_POINT: [u8; 3] = [0, 200, 255];

/// A cell window `[r0, r1) x [c0, c1)` of the global map, shown square.
#[derive(Clone, Copy, Debug)]
struct Window {
    r0: usize,
    c0: usize,
    side: usize,
}

impl Window {
    /// Tile pixel of map cell `(row, col)` (cell centre).
    fn to_px(self, cell: [usize; 2], tile: usize) -> [f32; 2] {
        let s = tile as f32 / self.side as f32;
        [
            (cell[1] as f32 + 0.5 - self.c0 as f32) * s,
            (cell[0] as f32 + 0.5 - self.r0 as f32) * s,
        ]
    }
}

/// The square window around the explored cells (and the trajectory), with
/// a margin, inside an `n x n` map.
fn window_of(explored: Option<&Array<f32>>, cells: &[[usize; 2]], n: usize) -> Window {
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0usize, usize::MAX, 0usize);
    let mut add = |r: usize, c: usize| {
        r0 = r0.min(r);
        r1 = r1.max(r + 1);
        c0 = c0.min(c);
        c1 = c1.max(c + 1);
    };
    if let Some(e) = explored {
        let d = e.data();
        for (i, v) in d.iter().enumerate().take(n * n) {
            if *v > 0.5 {
                add(i / n, i % n);
            }
        }
    }
    for c in cells {
        add(c[0], c[1]);
    }
    if r0 == usize::MAX {
        return Window {
            r0: 0,
            c0: 0,
            side: n,
        };
    }
    let side = ((r1 - r0).max(c1 - c0) + 16).min(n);
    let centre = |a: usize, b: usize| (a + b) / 2;
    let start = |m: usize| m.saturating_sub(side / 2).min(n - side);
    Window {
        r0: start(centre(r0, r1)),
        c0: start(centre(c0, c1)),
        side,
    }
}

fn semantic_colour(k: u8) -> [u8; 3] {
    SEMANTIC_PALETTE[(k as usize).min(SEMANTIC_PALETTE.len() - 1)]
}

/// A perceptual-ish dark-to-bright ramp (black, purple, orange, yellow).
fn heat(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [120.0, 28.0, 110.0],
        [240.0, 110.0, 30.0],
        [252.0, 240.0, 120.0],
    ];
    let t = t.clamp(0.0, 1.0) * 3.0;
    let k = (t.floor() as usize).min(2);
    let f = t - k as f32;
    let mut out = [0u8; 3];
    for (i, o) in out.iter_mut().enumerate() {
        *o = (STOPS[k][i] + f * (STOPS[k + 1][i] - STOPS[k][i])).round() as u8;
    }
    out
}

fn rgb_tile(rgb: &RgbImage, tile: usize) -> Pixels {
    let mut t = Pixels::new(tile, tile, [0; 3]);
    for y in 0..tile {
        for x in 0..tile {
            let (u, v) = (x * rgb.width / tile, y * rgb.height / tile);
            let p = rgb.pixel(u, v);
            t.put(x as i64, y as i64, [p[0], p[1], p[2]]);
        }
    }
    t
}

/// A tile of an `h x w` grid with a colour per cell (nearest).
fn grid_tile(
    tile: usize,
    win: Window,
    colour: impl Fn(usize, usize) -> [u8; 3],
    h: usize,
    w: usize,
) -> Pixels {
    let mut t = Pixels::new(tile, tile, [128; 3]);
    for y in 0..tile {
        for x in 0..tile {
            let r = win.r0 + y * win.side / tile;
            let c = win.c0 + x * win.side / tile;
            if r < h && c < w {
                t.put(x as i64, y as i64, colour(r, c));
            }
        }
    }
    t
}

fn blank(tile: usize) -> Pixels {
    Pixels::new(tile, tile, [160; 3])
}

struct Column {
    rgb: RgbImage,
    maps: MapSet,
    agent: Option<[usize; 2]>,
    goal: Option<[usize; 2]>,
    yaw: f32,
    upto: usize,
}

/// Draws the trajectory, agent, goal and view points over a map tile.
fn overlay(
    t: &mut Pixels,
    col: &Column,
    trajectory: &[[usize; 2]],
    view_points: &[[usize; 2]],
    win: Window,
    start_yaw: f32,
) {
    let tile = t.width;
    let s = tile as f32 / win.side as f32;
    let r = (1.5 * s).max(2.5);
    for v in view_points {
        let p = win.to_px(*v, tile);
        t.disc(p[0], p[1], (0.6 * s).max(1.0), VIEW_POINT);
    }
    for w in trajectory[..col.upto.min(trajectory.len())].windows(2) {
        t.line(
            win.to_px(w[0], tile),
            win.to_px(w[1], tile),
            TRAJECTORY,
            Some(0.6),
        );
    }
    if let Some(g) = col.goal {
        let p = win.to_px(g, tile);
        t.disc(p[0], p[1], r * 1.2, [255, 255, 255]);
        t.disc(p[0], p[1], r, GOAL);
    }
    if let Some(a) = col.agent {
        let p = win.to_px(a, tile);
        let rel = col.yaw - start_yaw;
        let d = 3.0 * r;
        t.line(
            p,
            [p[0] - rel.sin() * d, p[1] - rel.cos() * d],
            AGENT,
            Some(0.8),
        );
        t.disc(p[0], p[1], r, AGENT);
    }
}

/// Writes the figure strip of the recording at `path` into `dir`
/// (`<episode_id>.png`) and returns the file written.
pub fn write_strip(path: &Path, dir: &Path, opts: StripOptions) -> Result<PathBuf> {
    if opts.columns == 0 || opts.tile < 16 {
        return Err(VizError::Shape {
            what: "strip layout".into(),
            expected: "at least 1 column and tiles of at least 16 pixels".into(),
            found: format!("{} columns of {} pixels", opts.columns, opts.tile),
        });
    }
    // Pass 1: the trajectory and which steps have snapshots.
    let mut reader = open(path)?;
    let header: EpisodeHeader = header_of(&reader, path)?;
    let mut trajectory = Vec::new();
    let mut snap_steps = Vec::new();
    for s in reader.steps()? {
        let s = s?;
        let extra = extra_of(&s, path)?;
        if let Some(c) = extra.agent_cell {
            trajectory.push(c);
        }
        if s.maps.contains_key(maps::GLOBAL_SEMANTIC) {
            snap_steps.push(s.record.step);
        }
    }
    if snap_steps.is_empty() {
        return Err(VizError::Content {
            path: path.to_path_buf(),
            detail: format!(
                "no map snapshots (map `{}`) to draw; record with --snapshot-interval N > 0",
                maps::GLOBAL_SEMANTIC
            ),
        });
    }
    let k = opts.columns.min(snap_steps.len());
    let chosen: Vec<u32> = if k == 1 {
        vec![*snap_steps.last().expect("not empty")]
    } else {
        (0..k)
            .map(|i| snap_steps[i * (snap_steps.len() - 1) / (k - 1)])
            .collect()
    };
    // Pass 2: the chosen columns.
    let mut cols = Vec::new();
    let mut n_traj = 0usize;
    for s in reader.steps()? {
        let s = s?;
        let extra = extra_of(&s, path)?;
        if extra.agent_cell.is_some() {
            n_traj += 1;
        }
        if chosen.contains(&s.record.step) {
            cols.push(Column {
                rgb: s.rgb,
                agent: extra.agent_cell,
                goal: s.record.goal_cell,
                yaw: s.record.pose.yaw,
                upto: n_traj,
                maps: s.maps,
            });
        }
    }
    let n = header.map_size;
    let last = cols.last().expect("at least one column");
    let win = window_of(last.maps.get(maps::EXPLORED), &trajectory, n);
    let unc_max = cols
        .iter()
        .filter_map(|c| {
            c.maps
                .get(maps::TARGET_UNCERTAINTY)
                .or(c.maps.get(maps::TARGET_PROBABILITY))
        })
        .flat_map(|a| a.data().iter().copied())
        .fold(0.0f32, f32::max)
        .max(1e-12);

    let tile = opts.tile;
    let mut out = Pixels::new(
        PAD + cols.len() * (tile + PAD),
        PAD + ROWS.len() * (tile + PAD),
        [255; 3],
    );
    for (j, col) in cols.iter().enumerate() {
        let x0 = PAD + j * (tile + PAD);
        let at = |row: usize| PAD + row * (tile + PAD);
        out.paste(x0, at(0), &rgb_tile(&col.rgb, tile));

        let ego = match col.maps.get(maps::EGO_SEMANTIC) {
            Some(a) => {
                let (labels, w, h) = labels_of(a)?;
                let full = Window {
                    r0: 0,
                    c0: 0,
                    side: h.max(w),
                };
                let mut t = grid_tile(tile, full, |r, c| semantic_colour(labels[r * w + c]), h, w);
                let centre = (tile as f32) * ((h - 1) as f32 / 2.0 + 0.5) / h as f32;
                let rr = (tile as f32 / h as f32 * 1.5).max(2.5);
                t.line(
                    [centre, centre],
                    [centre, centre - 3.0 * rr],
                    AGENT,
                    Some(0.8),
                );
                t.disc(centre, centre, rr, AGENT);
                t
            }
            None => blank(tile),
        };
        out.paste(x0, at(1), &ego);

        let explored = col.maps.get(maps::EXPLORED).map(|a| a.data());
        let dim = |r: usize, c: usize, rgb: [u8; 3]| match explored {
            Some(e) if e[r * n + c] < 0.5 => rgb.map(|v| (v as f32 * 0.35) as u8),
            _ => rgb,
        };
        let global = match col.maps.get(maps::GLOBAL_SEMANTIC) {
            Some(a) => {
                let (labels, w, h) = labels_of(a)?;
                let mut t = grid_tile(
                    tile,
                    win,
                    |r, c| dim(r, c, semantic_colour(labels[r * w + c])),
                    h,
                    w,
                );
                overlay(
                    &mut t,
                    col,
                    &trajectory,
                    &header.gt_view_points,
                    win,
                    header.start.yaw,
                );
                t
            }
            None => blank(tile),
        };
        out.paste(x0, at(2), &global);

        let unc = col
            .maps
            .get(maps::TARGET_UNCERTAINTY)
            .or(col.maps.get(maps::TARGET_PROBABILITY));
        let unc_tile = match unc {
            Some(a) if a.shape().len() == 3 => {
                let (h, w) = (a.shape()[1], a.shape()[2]);
                let d = a.data();
                let mut t = grid_tile(tile, win, |r, c| heat(d[r * w + c] / unc_max), h, w);
                overlay(&mut t, col, &trajectory, &[], win, header.start.yaw);
                t
            }
            _ => blank(tile),
        };
        out.paste(x0, at(3), &unc_tile);
    }
    std::fs::create_dir_all(dir).map_err(|e| VizError::Png {
        path: dir.to_path_buf(),
        detail: format!("cannot create the folder: {e}"),
    })?;
    let file = dir.join(format!(
        "{}.png",
        crate::recorder::safe_id(&header.episode_id)
    ));
    out.write_png(&file)?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heat_ramp_ends() {
        assert_eq!(heat(0.0), [0, 0, 0]);
        assert_eq!(heat(1.0), [252, 240, 120]);
        assert_eq!(heat(2.0), heat(1.0));
    }

    #[test]
    fn window_covers_explored_cells_with_margin() {
        let n = 100;
        let mut e = vec![0.0f32; n * n];
        e[40 * n + 50] = 1.0;
        e[60 * n + 55] = 1.0;
        let a = Array::new(vec![1, n, n], e).unwrap();
        let w = window_of(Some(&a), &[], n);
        // Rows 40..=60 span 21 cells, columns 50..=55 six: side 21 + 16.
        assert_eq!(w.side, 21 + 16);
        assert!(w.r0 <= 40 && w.r0 + w.side > 60);
        assert!(w.c0 <= 50 && w.c0 + w.side > 55);
        let all = window_of(None, &[], n);
        assert_eq!((all.r0, all.c0, all.side), (0, 0, n));
    }
}
