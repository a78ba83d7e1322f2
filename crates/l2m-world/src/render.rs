//! Ray-cast rendering of RGB, depth and semantics.
//!
//! # Camera
//!
//! Exactly the model of [`CameraIntrinsics::ray`]: the camera sits
//! `camera.camera_height` above the floor at the pose's position, looks
//! along the pose's heading, level (no pitch or roll); camera `X` is the
//! agent's right, `Y` up, `-Z` forward. Pixel `(u, v)` looks along
//! `forward + xn * tan_x * right + yn * tan_y * up`, and a hit at parameter
//! `d` along that (unnormalised) ray is at planar depth `d`.
//!
//! # What a pixel reads
//!
//! * **Depth**: planar z-depth in metres, `f32`, in `[0, camera.max_depth]`.
//!   `0.0` means "no return": a ray that hits nothing (it leaves the house
//!   through an opening or passes over the edge of the floor) and, by
//!   default, a ray whose first hit is farther than `camera.max_depth`. With
//!   [`RenderOptions::clamp_far`] a far hit reads `camera.max_depth` instead
//!   (habitat's clipping); the reference's point filter (`0.5 < d < 3.0`)
//!   drops both.
//! * **Semantics**: the 27-class index of the first surface hit, at any
//!   distance: a solid's class, free-space (17) for the floor `z = 0` and the
//!   ceiling `z = scene.ceiling_height` over the house footprint (rooms and
//!   door openings), void (0) where nothing is hit.
//! * **RGB**: see the colour model below; black where nothing is hit.
//!
//! # Colour model
//!
//! `rgb = clamp(albedo * texture * shade * attenuation) * 255`, where
//!
//! * `albedo` is the class's base colour ([`base_colour`]) perturbed per
//!   instance: a hash of the instance id (the room id for floors and
//!   ceilings) scales brightness by a factor in `[0.75, 1.25]` and adds a
//!   tint of up to `+-0.1` to each channel, so two chairs differ in colour;
//!   the furniture classes that the map metrics and the ObjectNav goals use
//!   (chair, table, cushion, sofa, bed, counter, cabinet, toilet, fireplace
//!   and the rest) have distinct hues, so that colour alone separates them
//!   up to that perturbation and shape does the rest (a brown-for-all-wood
//!   palette left the CPU-sized segmenter unable to tell furniture from
//!   floor and doors);
//! * `texture = 1 + a * n(f * p) + a/2 * n(2.7 f * p)` with `n` a
//!   deterministic 3-D value noise in `[-1, 1]` of the world hit point `p`,
//!   with a per-class frequency `f` and amplitude `a` (fine fabric grain on
//!   cushions and sofas, coarse blotches on walls, strong variation on
//!   plants and pictures);
//! * `shade = 0.35 + 0.55 max(0, n.L) + 0.15 max(0, n.F)`: ambient plus a
//!   Lambertian key light from above, `L ~ (0.35, 0.55, 0.76)`, and a weak
//!   fill light `F ~ (-0.6, -0.3, -0.2)`, with `n` the face normal;
//! * `attenuation = 1 / (1 + 0.05 d)` with `d` the planar depth.
//!
//! Everything is a pure function of the scene and the pose, so rendering is
//! deterministic and independent of the number of threads.
//!
//! # Algorithm
//!
//! Solids are oriented boxes rotated about `z` only and the camera is level,
//! so every pixel of an image column shares one horizontal direction. Per
//! frame, boxes are culled to the columns their footprint spans; per column,
//! a 2-D slab test against each footprint gives the interval of planar depth
//! the column's vertical plane spends inside it, and the intervals are
//! sorted by entry. Per pixel, the 3-D hit is the first interval whose
//! height range the ray crosses inside it (exact ray/box intersection), with
//! an early exit once the entry exceeds the best hit; floor and ceiling are
//! analytic planes. Columns are split across threads with
//! [`std::thread::scope`].

use glam::{Vec2, Vec3};
use l2m_core::image::{DepthImage, LabelImage, RgbImage};
use l2m_core::{CameraIntrinsics, Observation, Pose2, SemanticClass};

use crate::agent::Footprint;
use crate::scene::{Material, MaterialKind, Scene};

/// Rendering options.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderOptions {
    /// Produce the semantic label image.
    pub semantic: bool,
    /// Worker threads; 0 uses [`std::thread::available_parallelism`].
    pub threads: usize,
    /// Hits farther than `camera.max_depth` read `max_depth` (habitat's
    /// clipping) instead of 0 ("no return", the default).
    pub clamp_far: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            semantic: true,
            threads: 0,
            clamp_far: false,
        }
    }
}

/// What a single ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Ray parameter of the hit (`origin + t * dir`).
    pub t: f32,
    /// World hit point.
    pub point: Vec3,
    /// Unit normal of the surface hit, facing the ray.
    pub normal: Vec3,
    /// Semantic class.
    pub class: SemanticClass,
    /// Index into `scene.solids`, or `None` for the floor and ceiling.
    pub solid: Option<usize>,
}

/// The base colour (linear RGB in `[0, 1]`) of each class before the
/// per-instance variation. Floor and ceiling are both free-space but get
/// different bases: this is the floor's; the ceiling is near white.
pub fn base_colour(class: SemanticClass) -> [f32; 3] {
    BASE[class.index()]
}

const BASE: [[f32; 3]; 27] = [
    [0.0, 0.0, 0.0],    // void
    [0.80, 0.16, 0.12], // chair
    [0.60, 0.45, 0.30], // door
    [0.85, 0.74, 0.12], // table
    [0.85, 0.22, 0.70], // cushion
    [0.16, 0.26, 0.80], // sofa
    [0.14, 0.70, 0.74], // bed
    [0.20, 0.55, 0.20], // plant
    [0.90, 0.90, 0.92], // sink
    [0.72, 0.62, 0.96], // toilet
    [0.08, 0.08, 0.10], // tv_monitor
    [0.70, 0.80, 0.85], // shower
    [0.92, 0.92, 0.88], // bathtub
    [0.92, 0.50, 0.10], // counter
    [0.75, 0.76, 0.78], // appliances
    [0.85, 0.83, 0.78], // structure
    [0.55, 0.50, 0.45], // other
    [0.62, 0.50, 0.38], // free-space (floor)
    [0.60, 0.40, 0.55], // picture
    [0.10, 0.48, 0.38], // cabinet
    [0.56, 0.76, 0.20], // chest_of_drawers
    [0.58, 0.18, 0.90], // stool
    [0.96, 0.62, 0.72], // towel
    [0.45, 0.08, 0.05], // fireplace
    [0.25, 0.25, 0.28], // gym_equipment
    [0.45, 0.50, 0.35], // seating
    [0.50, 0.45, 0.65], // clothes
];

const CEILING_BASE: [f32; 3] = [0.93, 0.93, 0.92];

/// Texture noise `(frequency per metre, amplitude)` per class.
const TEXTURE: [(f32, f32); 27] = [
    (1.0, 0.0),   // void
    (7.0, 0.18),  // chair
    (5.0, 0.12),  // door
    (6.0, 0.20),  // table
    (28.0, 0.14), // cushion
    (22.0, 0.12), // sofa
    (18.0, 0.08), // bed
    (14.0, 0.40), // plant
    (4.0, 0.04),  // sink
    (4.0, 0.03),  // toilet
    (2.0, 0.10),  // tv_monitor
    (9.0, 0.06),  // shower
    (4.0, 0.04),  // bathtub
    (11.0, 0.16), // counter
    (3.0, 0.06),  // appliances
    (1.6, 0.07),  // structure
    (8.0, 0.15),  // other
    (3.5, 0.16),  // free-space (floor; the ceiling uses a quarter)
    (12.0, 0.45), // picture
    (6.5, 0.16),  // cabinet
    (6.0, 0.16),  // chest_of_drawers
    (8.0, 0.18),  // stool
    (30.0, 0.12), // towel
    (9.0, 0.30),  // fireplace
    (5.0, 0.10),  // gym_equipment
    (20.0, 0.12), // seating
    (26.0, 0.20), // clothes
];

const AMBIENT: f32 = 0.35;
const KEY: f32 = 0.55;
const FILL: f32 = 0.15;
const ATTENUATION: f32 = 0.05;

fn key_light() -> Vec3 {
    Vec3::new(0.35, 0.55, 0.76).normalize()
}

fn fill_light() -> Vec3 {
    Vec3::new(-0.6, -0.3, -0.2).normalize()
}

/// 32-bit integer hash (a murmur3-style finaliser).
fn mix32(mut h: u32) -> u32 {
    h ^= h >> 16;
    h = h.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 13;
    h = h.wrapping_mul(0xC2B2_AE35);
    h ^ (h >> 16)
}

fn unit(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// `floor` for values well inside the `i32` range (cheaper than the libm
/// call on targets without SSE4.1).
fn ifloor(x: f32) -> i32 {
    let i = x as i32;
    i - i32::from((i as f32) > x)
}

/// Lattice value in `[-1, 1]` from the pre-multiplied corner coordinates.
fn lattice(hx: u32, hy: u32, hz: u32) -> f32 {
    let mut h = (hx ^ hy ^ hz).wrapping_mul(0x9E37_79B1);
    h ^= h >> 15;
    h = h.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 13;
    (h >> 8) as f32 * (2.0 / (1u32 << 24) as f32) - 1.0
}

/// Value noise in `[-1, 1]`, smooth (trilinear with smoothstep weights).
fn value_noise(p: Vec3, salt: u32) -> f32 {
    let (x, y, z) = (ifloor(p.x), ifloor(p.y), ifloor(p.z));
    let r = p - Vec3::new(x as f32, y as f32, z as f32);
    let w = r * r * (Vec3::splat(3.0) - 2.0 * r);
    const A: u32 = 0x8DA6_B343;
    const B: u32 = 0xD816_3841;
    const C: u32 = 0xCB1A_B31F;
    let (x0, x1) = (
        (x as u32).wrapping_mul(A) ^ salt,
        (x as u32).wrapping_add(1).wrapping_mul(A) ^ salt,
    );
    let (y0, y1) = (
        (y as u32).wrapping_mul(B),
        (y as u32).wrapping_add(1).wrapping_mul(B),
    );
    let (z0, z1) = (
        (z as u32).wrapping_mul(C),
        (z as u32).wrapping_add(1).wrapping_mul(C),
    );
    let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
    let x00 = lerp(lattice(x0, y0, z0), lattice(x1, y0, z0), w.x);
    let x10 = lerp(lattice(x0, y1, z0), lattice(x1, y1, z0), w.x);
    let x01 = lerp(lattice(x0, y0, z1), lattice(x1, y0, z1), w.x);
    let x11 = lerp(lattice(x0, y1, z1), lattice(x1, y1, z1), w.x);
    lerp(lerp(x00, x10, w.y), lerp(x01, x11, w.y), w.z)
}

/// The per-instance albedo: the base colour with a hashed brightness and
/// tint.
fn instance_albedo(base: [f32; 3], key: u32) -> Vec3 {
    let h0 = mix32(key.wrapping_mul(0x2C1B_3C6D) ^ 0x5151_5151);
    let h1 = mix32(h0 ^ 0x0123_4567);
    let h2 = mix32(h1 ^ 0x89AB_CDEF);
    let h3 = mix32(h2 ^ 0x7654_3210);
    let bright = 0.75 + 0.5 * unit(h0);
    let tint = Vec3::new(unit(h1), unit(h2), unit(h3)) * 0.2 - Vec3::splat(0.1);
    (Vec3::from(base) * bright + tint).clamp(Vec3::splat(0.02), Vec3::ONE)
}

/// The per-instance albedo of a material (format-2 scenes): a smaller
/// hashed brightness and tint than [`instance_albedo`], so that the
/// material, not the instance, sets the colour.
fn material_albedo(base: [f32; 3], key: u32) -> Vec3 {
    let h0 = mix32(key.wrapping_mul(0x2C1B_3C6D) ^ 0x7A7A_7A7A);
    let h1 = mix32(h0 ^ 0x0123_4567);
    let h2 = mix32(h1 ^ 0x89AB_CDEF);
    let h3 = mix32(h2 ^ 0x7654_3210);
    let bright = 0.88 + 0.24 * unit(h0);
    let tint = Vec3::new(unit(h1), unit(h2), unit(h3)) * 0.06 - Vec3::splat(0.03);
    (Vec3::from(base) * bright + tint).clamp(Vec3::splat(0.02), Vec3::ONE)
}

/// How a surface looks: albedo, texture and the ambient light on it.
#[derive(Clone, Copy, Debug)]
struct Look {
    albedo: Vec3,
    freq: f32,
    amp: f32,
    salt: u32,
    /// Unit grain direction (wood), or zero for isotropic noise.
    grain: Vec3,
    ambient: f32,
}

impl Look {
    /// A format-2 material, varied by `key`, in a room with `ambient`.
    fn of_material(m: &Material, key: u32, grain: Vec3, ambient: f32) -> Look {
        let grain = if m.kind == MaterialKind::Wood {
            grain
        } else {
            Vec3::ZERO
        };
        Look {
            albedo: material_albedo(m.colour, key),
            freq: m.frequency,
            amp: m.contrast,
            salt: mix32(key ^ 0xA5A5_0001),
            grain,
            ambient,
        }
    }
}

#[derive(Clone, Debug)]
struct RBox {
    fp: Footprint,
    z0: f32,
    z1: f32,
    class: u8,
    look: Look,
    corners: [Vec2; 4],
}

#[derive(Clone, Debug)]
struct FloorPatch {
    /// Room-interior rectangle (axis aligned) or door opening.
    fp: Footprint,
    floor: Look,
    ceiling: Look,
}

/// A box seen by the current frame, in camera-relative coordinates.
#[derive(Clone, Copy, Debug)]
struct VisBox {
    idx: u32,
    u0: u32,
    u1: u32,
    /// Camera position in the box's local frame.
    o: Vec2,
    /// The camera's forward and right vectors in the box's local frame.
    f: Vec2,
    r: Vec2,
}

/// Depth interval one column's vertical plane spends inside one footprint.
#[derive(Clone, Copy, Debug)]
struct Interval {
    a: f32,
    b: f32,
    z0: f32,
    z1: f32,
    idx: u32,
    /// World normal of the entry face.
    n: Vec2,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Surface {
    /// A solid and the normal of the face hit.
    Solid {
        idx: u32,
        normal: Vec3,
    },
    Floor(u32),
    Ceiling(u32),
}

/// A ray-casting renderer over one scene's oriented boxes.
#[derive(Clone, Debug)]
pub struct Renderer {
    boxes: Vec<RBox>,
    patches: Vec<FloorPatch>,
    ceiling: f32,
    /// Key light: unit direction and intensity; fill light likewise.
    key: (Vec3, f32),
    fill: (Vec3, f32),
}

const NEAR: f32 = 1e-5;

impl Renderer {
    /// Prepares the scene's solids, rooms and doors for rendering.
    pub fn new(scene: &Scene) -> Self {
        let v2 = scene.lighting.is_some() || !scene.materials.is_empty();
        let ambient_of = |room: Option<u32>| -> f32 {
            match &scene.lighting {
                None => AMBIENT,
                Some(l) => room
                    .and_then(|r| scene.room(r))
                    .and_then(|r| r.ambient)
                    .unwrap_or(l.ambient),
            }
        };
        let instance_room: std::collections::HashMap<u32, Option<u32>> =
            scene.instances.iter().map(|i| (i.id, i.room)).collect();
        let boxes = scene
            .solids
            .iter()
            .map(|s| {
                let (z0, z1) = s.z_range();
                let ci = s.class.index();
                let key = s.instance.wrapping_mul(31).wrapping_add(ci as u32);
                let room = instance_room.get(&s.instance).copied().flatten();
                let look = match s.material.and_then(|m| scene.materials.get(m as usize)) {
                    Some(m) => {
                        let h = s.half_extents;
                        let (sn, cs) = s.yaw.sin_cos();
                        let grain = if h[2] >= h[0].max(h[1]) {
                            Vec3::Z
                        } else if h[0] >= h[1] {
                            Vec3::new(cs, sn, 0.0)
                        } else {
                            Vec3::new(-sn, cs, 0.0)
                        };
                        Look::of_material(m, key, grain, ambient_of(room))
                    }
                    None => {
                        let (freq, amp) = TEXTURE[ci];
                        Look {
                            albedo: instance_albedo(BASE[ci], key),
                            freq,
                            amp,
                            salt: mix32(key ^ 0xA5A5_0001),
                            grain: Vec3::ZERO,
                            ambient: ambient_of(room),
                        }
                    }
                };
                RBox {
                    fp: Footprint::of_solid(s),
                    z0,
                    z1,
                    class: ci as u8,
                    look,
                    corners: s.footprint(),
                }
            })
            .collect();
        let (ffr, fam) = TEXTURE[SemanticClass::FreeSpace.index()];
        let v1_patch = |key: u32, ambient: f32| {
            let floor = Look {
                albedo: instance_albedo(BASE[SemanticClass::FreeSpace.index()], key),
                freq: ffr,
                amp: fam,
                salt: mix32(key),
                grain: Vec3::ZERO,
                ambient,
            };
            let ceiling = Look {
                albedo: instance_albedo(CEILING_BASE, key ^ 0xFFFF),
                amp: 0.25 * fam,
                salt: mix32(key) ^ 1,
                ..floor
            };
            (floor, ceiling)
        };
        let ceiling_material = Material {
            kind: MaterialKind::Painted,
            colour: CEILING_BASE,
            frequency: 1.5,
            contrast: 0.02,
        };
        let mut patches = Vec::new();
        for r in &scene.rooms {
            let key = r.id.wrapping_mul(7919).wrapping_add(1);
            let ambient = ambient_of(Some(r.id));
            let (floor, ceiling) = match r
                .floor_material
                .and_then(|m| scene.materials.get(m as usize))
            {
                Some(m) => (
                    Look::of_material(m, key, Vec3::X, ambient),
                    Look::of_material(&ceiling_material, key ^ 0xFFFF, Vec3::ZERO, ambient),
                ),
                None => v1_patch(key, ambient),
            };
            for (lo, hi) in r.rects() {
                patches.push(FloorPatch {
                    fp: Footprint {
                        center: 0.5 * (lo + hi),
                        axis: Vec2::X,
                        half: 0.5 * (hi - lo),
                    },
                    floor,
                    ceiling,
                });
            }
        }
        for d in &scene.doors {
            let key = d.id.wrapping_mul(104_729).wrapping_add(0x00D0_0000);
            // A door opening takes the look of the first room it joins.
            let room = if v2 {
                patches
                    .iter()
                    .find(|p| p.fp.contains(Vec2::from(d.center)))
                    .map(|p| (p.floor, p.ceiling))
            } else {
                None
            };
            let (floor, ceiling) =
                room.unwrap_or_else(|| v1_patch(key, ambient_of(Some(d.rooms[0]))));
            patches.push(FloorPatch {
                fp: Footprint::of_door(d),
                floor,
                ceiling,
            });
        }
        let (key, fill) = match &scene.lighting {
            None => ((key_light(), KEY), (fill_light(), FILL)),
            Some(l) => ((Vec3::from(l.direction), l.intensity), (Vec3::Z, 0.0)),
        };
        Self {
            boxes,
            patches,
            ceiling: scene.ceiling_height,
            key,
            fill,
        }
    }

    /// The floor patch (room or door opening) containing `p`, if any.
    fn patch_at(&self, p: Vec2) -> Option<u32> {
        self.patches
            .iter()
            .position(|f| f.fp.contains(p))
            .map(|i| i as u32)
    }

    /// Brute-force single ray query against every solid, the floor and the
    /// ceiling (no acceleration; for tests and one-off probes). `dir` need
    /// not be unit length; the hit is at `origin + t * dir` with `t > 0`.
    pub fn cast_ray(&self, origin: Vec3, dir: Vec3) -> Option<RayHit> {
        let mut best: Option<RayHit> = None;
        for (i, b) in self.boxes.iter().enumerate() {
            let ax = b.fp.axis;
            let py = ax.perp();
            let d2 = origin.truncate() - b.fp.center;
            let o = Vec3::new(d2.dot(ax), d2.dot(py), origin.z - 0.5 * (b.z0 + b.z1));
            let g = Vec3::new(dir.truncate().dot(ax), dir.truncate().dot(py), dir.z);
            let h = Vec3::new(b.fp.half.x, b.fp.half.y, 0.5 * (b.z1 - b.z0));
            let mut tn = f32::NEG_INFINITY;
            let mut tf = f32::INFINITY;
            let mut axis = 0;
            let mut ok = true;
            for k in 0..3 {
                if g[k].abs() < 1e-12 {
                    if o[k].abs() > h[k] {
                        ok = false;
                        break;
                    }
                    continue;
                }
                let t1 = (-h[k] - o[k]) / g[k];
                let t2 = (h[k] - o[k]) / g[k];
                let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
                if lo > tn {
                    tn = lo;
                    axis = k;
                }
                tf = tf.min(hi);
            }
            if !ok || tn > tf || tn <= NEAR {
                continue;
            }
            if best.is_some_and(|h| h.t <= tn) {
                continue;
            }
            let s = -g[axis].signum();
            let normal = match axis {
                0 => (ax * s).extend(0.0),
                1 => (py * s).extend(0.0),
                _ => Vec3::new(0.0, 0.0, s),
            };
            best = Some(RayHit {
                t: tn,
                point: origin + dir * tn,
                normal,
                class: SemanticClass::from_index(b.class as usize).unwrap_or(SemanticClass::Void),
                solid: Some(i),
            });
        }
        for (plane, normal_z) in [(0.0f32, 1.0f32), (self.ceiling, -1.0)] {
            if dir.z.abs() < 1e-12 {
                continue;
            }
            let t = (plane - origin.z) / dir.z;
            if t <= NEAR || best.is_some_and(|h| h.t <= t) {
                continue;
            }
            let p = origin + dir * t;
            if self.patch_at(p.truncate()).is_some() {
                best = Some(RayHit {
                    t,
                    point: p,
                    normal: Vec3::new(0.0, 0.0, normal_z),
                    class: SemanticClass::FreeSpace,
                    solid: None,
                });
            }
        }
        best
    }

    /// Renders RGB, planar depth and (if `opts.semantic`) semantic labels at
    /// `pose` with `camera`.
    pub fn render(
        &self,
        pose: &Pose2,
        camera: &CameraIntrinsics,
        opts: &RenderOptions,
    ) -> Observation {
        let (w, h) = (camera.width, camera.height);
        let mut rgb_cm = vec![0u8; w * h * 3];
        let mut depth_cm = vec![0f32; w * h];
        let mut label_cm = vec![0u8; w * h];
        if w > 0 && h > 0 {
            let vis = self.visible(pose, camera);
            let threads = if opts.threads == 0 {
                std::thread::available_parallelism().map_or(1, |n| n.get())
            } else {
                opts.threads
            }
            .clamp(1, w);
            let per = w.div_ceil(threads);
            let ctx = FrameCtx {
                r: self,
                far: if opts.clamp_far {
                    camera.max_depth
                } else {
                    0.0
                },
                pose,
                camera,
                vis: &vis,
            };
            if threads == 1 {
                ctx.columns(0, &mut rgb_cm, &mut depth_cm, &mut label_cm);
            } else {
                std::thread::scope(|s| {
                    let chunks = rgb_cm
                        .chunks_mut(per * h * 3)
                        .zip(depth_cm.chunks_mut(per * h))
                        .zip(label_cm.chunks_mut(per * h))
                        .enumerate();
                    for (i, ((rc, dc), lc)) in chunks {
                        let ctx = &ctx;
                        s.spawn(move || ctx.columns(i * per, rc, dc, lc));
                    }
                });
            }
        }
        // Column-major to row-major.
        let mut rgb = RgbImage::new(w, h, 3, 0);
        let mut depth = DepthImage::new(w, h, 1, 0.0);
        let mut label = LabelImage::new(w, h, 1, 0);
        for u in 0..w {
            for v in 0..h {
                let src = u * h + v;
                let dst = v * w + u;
                rgb.data[3 * dst..3 * dst + 3].copy_from_slice(&rgb_cm[3 * src..3 * src + 3]);
                depth.data[dst] = depth_cm[src];
                label.data[dst] = label_cm[src];
            }
        }
        Observation {
            rgb,
            depth,
            semantic: opts.semantic.then_some(label),
            pose: *pose,
        }
    }

    /// Culls boxes to the image columns their footprint can cover.
    fn visible(&self, pose: &Pose2, camera: &CameraIntrinsics) -> Vec<VisBox> {
        let p = pose.position();
        let f = pose.forward();
        let r = pose.right();
        let tx = camera.tan_x();
        let wmax = camera.width.saturating_sub(1) as f32;
        let mut out = Vec::with_capacity(self.boxes.len());
        for (i, b) in self.boxes.iter().enumerate() {
            let mut all_front = true;
            let mut all_behind = true;
            let mut smin = f32::INFINITY;
            let mut smax = f32::NEG_INFINITY;
            for c in b.corners {
                let d = c - p;
                let fc = d.dot(f);
                let rc = d.dot(r);
                if fc > 0.0 {
                    all_behind = false;
                }
                if fc > 1e-4 {
                    let s = rc / fc;
                    smin = smin.min(s);
                    smax = smax.max(s);
                } else {
                    all_front = false;
                }
            }
            if all_behind {
                // The convex footprint lies behind the camera plane.
                continue;
            }
            let (u0, u1) = if all_front && camera.width > 1 {
                let ua = (smin / tx + 1.0) * 0.5 * wmax;
                let ub = (smax / tx + 1.0) * 0.5 * wmax;
                if ub < -1.0 || ua > wmax + 1.0 {
                    continue;
                }
                (
                    (ua.floor() - 1.0).clamp(0.0, wmax) as u32,
                    (ub.ceil() + 1.0).clamp(0.0, wmax) as u32,
                )
            } else {
                (0, wmax as u32)
            };
            let ax = b.fp.axis;
            let py = ax.perp();
            let d = p - b.fp.center;
            out.push(VisBox {
                idx: i as u32,
                u0,
                u1,
                o: Vec2::new(d.dot(ax), d.dot(py)),
                f: Vec2::new(f.dot(ax), f.dot(py)),
                r: Vec2::new(r.dot(ax), r.dot(py)),
            });
        }
        out
    }
}

struct FrameCtx<'a> {
    r: &'a Renderer,
    /// Depth written for hits beyond `camera.max_depth`.
    far: f32,
    pose: &'a Pose2,
    camera: &'a CameraIntrinsics,
    vis: &'a [VisBox],
}

impl FrameCtx<'_> {
    /// Renders columns `u0..` into column-major buffers.
    fn columns(&self, u0: usize, rgb: &mut [u8], depth: &mut [f32], label: &mut [u8]) {
        let h = self.camera.height;
        let ncols = depth.len() / h;
        let mut iv: Vec<Interval> = Vec::with_capacity(64);
        let tx = self.camera.tan_x();
        let ty = self.camera.tan_y();
        let p = self.pose.position();
        let fwd = self.pose.forward();
        let right = self.pose.right();
        let ch = self.camera.camera_height;
        for j in 0..ncols {
            let u = u0 + j;
            let (xn, _) = self.camera.normalised(u as f32, 0.0);
            let s = xn * tx;
            let g = fwd + right * s;
            iv.clear();
            for vb in self.vis {
                if (u as u32) < vb.u0 || (u as u32) > vb.u1 {
                    continue;
                }
                let b = &self.r.boxes[vb.idx as usize];
                if let Some(it) = slab2(vb.o, vb.f + vb.r * s, b, vb.idx) {
                    iv.push(it);
                }
            }
            iv.sort_unstable_by(|x, y| x.a.total_cmp(&y.a));
            for v in 0..h {
                let (_, yn) = self.camera.normalised(u as f32, v as f32);
                let k = yn * ty;
                let hit = self.r.trace_column(&iv, p, g, ch, k);
                let k_out = j * h + v;
                let (d, surf) = match hit {
                    Some(x) => x,
                    None => {
                        depth[k_out] = 0.0;
                        label[k_out] = 0;
                        rgb[3 * k_out..3 * k_out + 3].fill(0);
                        continue;
                    }
                };
                depth[k_out] = if d <= self.camera.max_depth {
                    d
                } else {
                    self.far
                };
                let point = (p + g * d).extend(ch + k * d);
                let (cls, colour) = self.r.shade(surf, point, d);
                label[k_out] = cls;
                rgb[3 * k_out..3 * k_out + 3].copy_from_slice(&colour);
            }
        }
    }
}

/// 2-D slab test of the column direction `g` (in the box's local frame, from
/// local camera position `o`) against a footprint.
fn slab2(o: Vec2, g: Vec2, b: &RBox, idx: u32) -> Option<Interval> {
    let hh = b.fp.half;
    let mut a = f32::NEG_INFINITY;
    let mut e = f32::INFINITY;
    let mut axis = 0usize;
    let mut sign = 0.0f32;
    for k in 0..2 {
        if g[k].abs() < 1e-12 {
            if o[k].abs() > hh[k] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / g[k];
        let t1 = (-hh[k] - o[k]) * inv;
        let t2 = (hh[k] - o[k]) * inv;
        let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
        if lo > a {
            a = lo;
            axis = k;
            sign = if g[k] > 0.0 { -1.0 } else { 1.0 };
        }
        e = e.min(hi);
    }
    if a > e || e <= NEAR {
        return None;
    }
    let n = if axis == 0 {
        b.fp.axis * sign
    } else {
        b.fp.axis.perp() * sign
    };
    Some(Interval {
        a,
        b: e,
        z0: b.z0,
        z1: b.z1,
        idx,
        n,
    })
}

fn first_solid(iv: &[Interval], ch: f32, k: f32, bound: f32) -> Option<(f32, Surface)> {
    let mut best = bound;
    let mut found = None;
    for it in iv {
        if it.a >= best {
            break;
        }
        let (t0, t1) = if k.abs() < 1e-12 {
            if ch < it.z0 || ch > it.z1 {
                continue;
            }
            (f32::NEG_INFINITY, f32::INFINITY)
        } else {
            let ta = (it.z0 - ch) / k;
            let tb = (it.z1 - ch) / k;
            if ta < tb { (ta, tb) } else { (tb, ta) }
        };
        let enter = it.a.max(t0);
        let exit = it.b.min(t1);
        if enter <= exit && enter > NEAR && enter < best {
            best = enter;
            let normal = if it.a >= t0 {
                it.n.extend(0.0)
            } else if k < 0.0 {
                Vec3::Z
            } else {
                Vec3::NEG_Z
            };
            found = Some((
                enter,
                Surface::Solid {
                    idx: it.idx,
                    normal,
                },
            ));
        }
    }
    found
}

impl Renderer {
    /// First surface along the column ray `(p + g d, ch + k d)`.
    fn trace_column(
        &self,
        iv: &[Interval],
        p: Vec2,
        g: Vec2,
        ch: f32,
        k: f32,
    ) -> Option<(f32, Surface)> {
        let plane = if k < 0.0 {
            Some((-ch / k, false))
        } else if k > 0.0 {
            Some(((self.ceiling - ch) / k, true))
        } else {
            None
        };
        match plane {
            Some((dp, is_ceiling)) if dp > NEAR => {
                if let Some(hit) = first_solid(iv, ch, k, dp) {
                    return Some(hit);
                }
                if let Some(pi) = self.patch_at(p + g * dp) {
                    return Some((
                        dp,
                        if is_ceiling {
                            Surface::Ceiling(pi)
                        } else {
                            Surface::Floor(pi)
                        },
                    ));
                }
                // Off the house footprint: the ray passes the plane.
                first_solid(iv, ch, k, f32::INFINITY)
            }
            _ => first_solid(iv, ch, k, f32::INFINITY),
        }
    }

    /// Class index and colour of a hit.
    fn shade(&self, surf: Surface, point: Vec3, d: f32) -> (u8, [u8; 3]) {
        let (cls, look, normal) = match surf {
            Surface::Solid { idx, normal } => {
                let b = &self.boxes[idx as usize];
                (b.class, &b.look, normal)
            }
            Surface::Floor(pi) => (17, &self.patches[pi as usize].floor, Vec3::Z),
            Surface::Ceiling(pi) => (17, &self.patches[pi as usize].ceiling, Vec3::NEG_Z),
        };
        let mut q = point * look.freq;
        if look.grain != Vec3::ZERO {
            // Wood: stretch the noise along the grain.
            q -= look.grain * (0.85 * q.dot(look.grain));
        }
        let (amp, salt) = (look.amp, look.salt);
        let tex =
            1.0 + amp * value_noise(q, salt) + 0.5 * amp * value_noise(q * 2.7, salt ^ 0x5EED);
        let shade = look.ambient
            + self.key.1 * normal.dot(self.key.0).max(0.0)
            + self.fill.1 * normal.dot(self.fill.0).max(0.0);
        let att = 1.0 / (1.0 + ATTENUATION * d);
        // Non-negative, so truncating `c + 0.5` rounds to nearest.
        let c = (look.albedo * (tex * shade * att)).clamp(Vec3::ZERO, Vec3::ONE) * 255.0 + 0.5;
        (cls, [c.x as u8, c.y as u8, c.z as u8])
    }
}
