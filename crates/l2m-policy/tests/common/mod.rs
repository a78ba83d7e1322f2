//! Test worlds drawn as ASCII art, and a tiny simulator on them.
#![allow(dead_code)]

use l2m_core::{Action, Pose2, SemanticClass, StepOutcome};
use l2m_policy::MapView;
use l2m_policy::view::heading_vector;

/// An owned map: `#` wall (explored, occupied), `.` free (explored),
/// `?` unknown, `T` a target-class object (explored, occupied, semantic 1).
pub struct OwnedMap {
    pub rows: usize,
    pub cols: usize,
    pub cell: f32,
    pub occ: Vec<f32>,
    pub sem: Vec<f32>,
    pub explored: Vec<bool>,
    pub walls: Vec<bool>,
}

pub const TARGET: SemanticClass = SemanticClass::Chair;

impl OwnedMap {
    pub fn from_ascii(art: &str) -> Self {
        let lines: Vec<&str> = art
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        let rows = lines.len();
        let cols = lines[0].len();
        let hw = rows * cols;
        let mut m = OwnedMap {
            rows,
            cols,
            cell: 0.1,
            occ: vec![0.0; 3 * hw],
            sem: vec![0.0; 27 * hw],
            explored: vec![false; hw],
            walls: vec![false; hw],
        };
        for (r, line) in lines.iter().enumerate() {
            assert_eq!(line.len(), cols, "ragged row {r}");
            for (c, ch) in line.chars().enumerate() {
                let i = r * cols + c;
                match ch {
                    '#' | 'T' => {
                        m.occ[hw + i] = 1.0;
                        m.explored[i] = true;
                        m.walls[i] = true;
                        if ch == 'T' {
                            m.sem[TARGET.index() * hw + i] = 1.0;
                        }
                    }
                    '.' => {
                        m.occ[2 * hw + i] = 1.0;
                        m.explored[i] = true;
                    }
                    '?' => {
                        for k in 0..3 {
                            m.occ[k * hw + i] = 1.0 / 3.0;
                        }
                    }
                    other => panic!("unknown map char {other:?}"),
                }
            }
        }
        m
    }

    /// An all-unknown map of the same size that keeps the true walls for simulation.
    pub fn forget(&self) -> Self {
        let hw = self.rows * self.cols;
        OwnedMap {
            rows: self.rows,
            cols: self.cols,
            cell: self.cell,
            occ: vec![1.0 / 3.0; 3 * hw],
            sem: vec![0.0; 27 * hw],
            explored: vec![false; hw],
            walls: self.walls.clone(),
        }
    }

    pub fn view(&self, agent: (usize, usize), yaw: f32) -> MapView<'_> {
        MapView {
            rows: self.rows,
            cols: self.cols,
            cell_size: self.cell,
            occupancy: &self.occ,
            semantic: Some(&self.sem),
            uncertainty: None,
            explored: &self.explored,
            coverage: None,
            agent_cell: agent,
            agent_yaw_in_map: yaw,
        }
    }

    pub fn wall(&self, r: f32, c: f32) -> bool {
        if r < 0.0 || c < 0.0 || r >= self.rows as f32 || c >= self.cols as f32 {
            return true;
        }
        self.walls[r as usize * self.cols + c as usize]
    }
}

/// An agent at a continuous cell position with a heading in the map frame;
/// forward moves 0.25 m (2.5 cells), blocked (no motion) if the agent's disk
/// of 0.15 m would touch a wall cell anywhere along the move.
pub struct Sim {
    pub r: f32,
    pub c: f32,
    pub yaw: f32,
    pub turn: f32,
}

impl Sim {
    pub fn new(cell: (usize, usize), yaw: f32) -> Self {
        Sim {
            r: cell.0 as f32 + 0.5,
            c: cell.1 as f32 + 0.5,
            yaw,
            turn: 10f32.to_radians(),
        }
    }

    pub fn cell(&self) -> (usize, usize) {
        (self.r.floor() as usize, self.c.floor() as usize)
    }

    /// The pose as a world pose (x = col, y = -row, metres); only distances matter.
    pub fn pose(&self, cell: f32) -> Pose2 {
        Pose2::new(self.c * cell, -self.r * cell, self.yaw)
    }

    fn free_disk(&self, world: &OwnedMap, r: f32, c: f32) -> bool {
        let rad = 1.4;
        let n = 8;
        if world.wall(r, c) {
            return false;
        }
        (0..n).all(|k| {
            let a = k as f32 * std::f32::consts::TAU / n as f32;
            !world.wall(r + rad * a.cos(), c + rad * a.sin())
        })
    }

    pub fn step(&mut self, world: &OwnedMap, a: Action) -> StepOutcome {
        let mut collided = false;
        match a {
            Action::TurnLeft => self.yaw = l2m_core::wrap_angle(self.yaw + self.turn),
            Action::TurnRight => self.yaw = l2m_core::wrap_angle(self.yaw - self.turn),
            Action::MoveForward => {
                let (dr, dc) = heading_vector(self.yaw);
                let ok = (1..=5).all(|k| {
                    let t = 0.5 * k as f32;
                    self.free_disk(world, self.r + dr * t, self.c + dc * t)
                });
                if ok {
                    self.r += 2.5 * dr;
                    self.c += 2.5 * dc;
                } else {
                    collided = true;
                }
            }
            Action::Stop => {}
        }
        StepOutcome {
            pose: self.pose(world.cell),
            collided,
            stopped: a == Action::Stop,
        }
    }
}
