//! Scene files, procedural houses and the default sets.
//!
//! The geometric checks here (flood fill, box overlap) are written
//! independently of the generator's own placement checks.

#![allow(clippy::unwrap_used)] // test and benchmark code may unwrap

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::OnceLock;

use glam::Vec2;
use l2m_core::{GoalCategory, SemanticClass};
use l2m_world::house::{HouseConfig, generate_house, try_generate_house};
use l2m_world::scene::{SceneBuilder, hand_built};
use l2m_world::sets::{Split, World, default_scene_names, generate_scene, world_set};
use l2m_world::{RoomKind, Scene, SceneError, Solid};

/// World v1's two sets, train then val.
fn v1_scenes() -> &'static [Scene] {
    static CELL: OnceLock<Vec<Scene>> = OnceLock::new();
    CELL.get_or_init(|| {
        let mut v = world_set(World::V1, Split::Train);
        v.extend(world_set(World::V1, Split::Val));
        v
    })
}

fn v1_val_scenes() -> &'static [Scene] {
    &v1_scenes()[World::V1.count(Split::Train)..]
}

/// The default sets (world v2), train then val, as `generate_scene` makes
/// them.
fn default_scenes() -> &'static [Scene] {
    static CELL: OnceLock<Vec<Scene>> = OnceLock::new();
    CELL.get_or_init(|| {
        let mut v = Vec::new();
        for split in Split::ALL {
            for i in 0..split.count() {
                v.push(generate_scene(split, i));
            }
        }
        v
    })
}

fn default_val_scenes() -> &'static [Scene] {
    &default_scenes()[Split::Train.count()..]
}

fn default_train_scenes() -> &'static [Scene] {
    &default_scenes()[..Split::Train.count()]
}

/// Every house the geometric checks run over: every default house and
/// world v1's sets.
fn checked_scenes() -> impl Iterator<Item = &'static Scene> {
    default_scenes().iter().chain(v1_scenes())
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("l2m-world-scenes-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

// --- geometry helpers (independent of the generator) -----------------------

fn footprint_distance(s: &Solid, p: Vec2) -> f32 {
    let c = Vec2::new(s.center[0], s.center[1]);
    let (sn, cs) = s.yaw.sin_cos();
    let d = p - c;
    let l = Vec2::new(cs * d.x + sn * d.y, -sn * d.x + cs * d.y);
    let dx = (l.x.abs() - s.half_extents[0]).max(0.0);
    let dy = (l.y.abs() - s.half_extents[1]).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// Penetration depth of two footprints (0 if separated), by the separating
/// axis theorem.
fn overlap_depth(a: &Solid, b: &Solid) -> f32 {
    let axes = |s: &Solid| {
        let (sn, cs) = s.yaw.sin_cos();
        [Vec2::new(cs, sn), Vec2::new(-sn, cs)]
    };
    let (aa, ab) = (axes(a), axes(b));
    let d = Vec2::new(b.center[0] - a.center[0], b.center[1] - a.center[1]);
    let mut depth = f32::INFINITY;
    for u in aa.iter().chain(ab.iter()) {
        let ra = a.half_extents[0] * u.dot(aa[0]).abs() + a.half_extents[1] * u.dot(aa[1]).abs();
        let rb = b.half_extents[0] * u.dot(ab[0]).abs() + b.half_extents[1] * u.dot(ab[1]).abs();
        depth = depth.min(ra + rb - d.dot(*u).abs());
    }
    depth.max(0.0)
}

/// Flood fill at 5 cm for a disc of `radius`: cells inside a room or a door
/// opening, farther than `radius` from every solid that reaches into
/// `[0.02, 1.5]` m. Returns, per room, how many of its cells were reached
/// from the first free cell of room 0, and how many were free at all.
fn reachability(scene: &Scene, radius: f32) -> Vec<(usize, usize)> {
    let cell = 0.05;
    let (lo, hi) = scene.bounds();
    let lo = lo - Vec2::splat(0.2);
    let nx = ((hi.x + 0.2 - lo.x) / cell).ceil() as usize;
    let ny = ((hi.y + 0.2 - lo.y) / cell).ceil() as usize;
    let center =
        |i: usize, j: usize| lo + Vec2::new((i as f32 + 0.5) * cell, (j as f32 + 0.5) * cell);
    let mut floor = vec![false; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            let p = center(i, j);
            let in_room = scene.rooms.iter().any(|r| r.contains(p));
            let in_door = scene.doors.iter().any(|d| {
                let along = if d.yaw.abs() < 1e-3 { Vec2::X } else { Vec2::Y };
                let q = p - Vec2::from(d.center);
                q.dot(along).abs() <= d.width / 2.0
                    && q.perp_dot(along).abs() <= d.depth / 2.0 + 0.01
            });
            floor[j * nx + i] = in_room || in_door;
        }
    }
    for s in &scene.solids {
        let (z0, z1) = s.z_range();
        if z1 < 0.02 || z0 > 1.5 {
            continue;
        }
        let fp = s.footprint();
        let mut a = Vec2::splat(f32::INFINITY);
        let mut b = Vec2::splat(f32::NEG_INFINITY);
        for c in fp {
            a = a.min(c);
            b = b.max(c);
        }
        let i0 = (((a.x - radius - lo.x) / cell).floor().max(0.0)) as usize;
        let j0 = (((a.y - radius - lo.y) / cell).floor().max(0.0)) as usize;
        let i1 = (((b.x + radius - lo.x) / cell).ceil() as usize).min(nx);
        let j1 = (((b.y + radius - lo.y) / cell).ceil() as usize).min(ny);
        for j in j0..j1 {
            for i in i0..i1 {
                if footprint_distance(s, center(i, j)) <= radius {
                    floor[j * nx + i] = false;
                }
            }
        }
    }
    let r0 = &scene.rooms[0];
    let cell_of = |p: Vec2| {
        let q = (p - lo) / cell;
        q.y as usize * nx + q.x as usize
    };
    // Start in front of a door of room 0 (or at its first free cell).
    let door_start = scene
        .doors
        .iter()
        .find(|d| d.rooms.contains(&r0.id))
        .and_then(|d| {
            let along = if d.yaw.abs() < 1e-3 { Vec2::X } else { Vec2::Y };
            let across = Vec2::new(-along.y, along.x);
            [1.0f32, -1.0]
                .into_iter()
                .map(|sgn| Vec2::from(d.center) + across * sgn * (d.depth / 2.0 + 0.35))
                .find(|p| r0.contains(*p))
                .map(cell_of)
        });
    let start = door_start
        .or_else(|| (0..nx * ny).find(|&k| floor[k] && r0.contains(center(k % nx, k / nx))))
        .expect("room 0 has free floor");
    assert!(
        floor[start],
        "{}: the door approach of room 0 is blocked",
        scene.name
    );
    let mut seen = vec![false; nx * ny];
    let mut stack = vec![start];
    seen[start] = true;
    while let Some(k) = stack.pop() {
        let (i, j) = (k % nx, k / nx);
        let mut nb = Vec::with_capacity(4);
        if i > 0 {
            nb.push(k - 1);
        }
        if i + 1 < nx {
            nb.push(k + 1);
        }
        if j > 0 {
            nb.push(k - nx);
        }
        if j + 1 < ny {
            nb.push(k + nx);
        }
        for m in nb {
            if floor[m] && !seen[m] {
                seen[m] = true;
                stack.push(m);
            }
        }
    }
    scene
        .rooms
        .iter()
        .map(|r| {
            let mut reached = 0;
            let mut free = 0;
            for k in 0..nx * ny {
                if floor[k] && r.contains(center(k % nx, k / nx)) {
                    free += 1;
                    if seen[k] {
                        reached += 1;
                    }
                }
            }
            (reached, free)
        })
        .collect()
}

// --- determinism ---------------------------------------------------------

#[test]
fn same_seed_same_house_and_different_seeds_differ() {
    let cfg = HouseConfig::default();
    let a = generate_house("h", 42, &cfg);
    let b = generate_house("h", 42, &cfg);
    assert_eq!(a, b);
    let c = generate_house("h", 43, &cfg);
    assert_ne!(a.solids, c.solids);
    assert_eq!(generate_scene(Split::Val, 3), default_val_scenes()[3]);
    assert_eq!(default_val_scenes()[3].name, "val_003");
    // The two splits' houses differ, in both worlds.
    for (val, train) in [
        (default_val_scenes(), default_train_scenes()),
        (
            v1_val_scenes(),
            &v1_scenes()[..World::V1.count(Split::Train)],
        ),
    ] {
        for v in val {
            for t in train {
                assert_ne!(v.solids, t.solids);
            }
        }
    }
}

#[test]
fn bad_config_names_the_field() {
    let cfg = HouseConfig {
        min_rooms: 2,
        ..HouseConfig::default()
    };
    let e = try_generate_house("x", 1, &cfg).unwrap_err();
    assert_eq!(e.field, "min_rooms");
    let cfg = HouseConfig {
        wall_thickness: f32::NAN,
        ..HouseConfig::default()
    };
    assert_eq!(
        try_generate_house("x", 1, &cfg).unwrap_err().field,
        "wall_thickness"
    );
    let cfg = HouseConfig {
        door_width: [0.3, 0.4],
        ..HouseConfig::default()
    };
    assert!(
        try_generate_house("x", 1, &cfg)
            .unwrap_err()
            .to_string()
            .contains("door_width")
    );
}

#[test]
fn room_count_range_is_respected() {
    for seed in 0..12 {
        let cfg = HouseConfig {
            min_rooms: 3,
            max_rooms: 4,
            ..HouseConfig::default()
        };
        let s = generate_house("small", seed, &cfg);
        assert!((3..=4).contains(&s.rooms.len()));
        s.validate().unwrap();
    }
    let cfg = HouseConfig {
        min_rooms: 10,
        max_rooms: 10,
        ..HouseConfig::default()
    };
    let s = generate_house("big", 5, &cfg);
    assert_eq!(s.rooms.len(), 10);
    assert!(reachability(&s, 0.18).iter().all(|&(r, _)| r > 0));
}

// --- round trip -------------------------------------------------------------

#[test]
fn save_load_round_trip_json_and_gz() {
    let dir = temp_dir("roundtrip");
    for (k, s) in default_val_scenes().iter().enumerate() {
        let ext = if k % 2 == 0 { "json" } else { "json.gz" };
        let p = dir.join(format!("{}.{ext}", s.name));
        s.save(&p).unwrap();
        let back = Scene::load(&p).unwrap();
        assert_eq!(&back, s, "{}", p.display());
    }
    // The string form round-trips too, and gz files really are gzip.
    let s = &v1_scenes()[0];
    assert_eq!(
        &Scene::from_json_str(&s.to_json_string(), "mem").unwrap(),
        s
    );
    let gz = std::fs::read(dir.join("val_001.json.gz")).unwrap();
    assert_eq!(&gz[..2], &[0x1f, 0x8b]);
    // No temporary files are left behind.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn invalid_scene_is_not_saved_and_old_file_survives() {
    let dir = temp_dir("atomic");
    let p = dir.join("s.json");
    let good = hand_built::box_room();
    good.save(&p).unwrap();
    let mut bad = good.clone();
    bad.solids[0].half_extents[2] = -1.0;
    assert!(matches!(bad.save(&p), Err(SceneError::Invalid { .. })));
    assert_eq!(Scene::load(&p).unwrap(), good);
    std::fs::remove_dir_all(&dir).unwrap();
}

// --- bad input ----------------------------------------------------------------

fn field_of(e: &SceneError) -> String {
    match e {
        SceneError::Invalid { field, .. } | SceneError::Parse { field, .. } => field.clone(),
        SceneError::Io { .. } | SceneError::Write(_) => "<io>".into(),
    }
}

#[test]
fn each_bad_field_is_named() {
    let base = hand_built::box_room();
    let cases: Vec<(Box<dyn Fn(&mut Scene)>, &str)> = vec![
        (Box::new(|s| s.format_version = 7), "format_version"),
        (Box::new(|s| s.name = " ".into()), "name"),
        (Box::new(|s| s.ceiling_height = 0.0), "ceiling_height"),
        (
            Box::new(|s| s.solids[4].half_extents[1] = -0.5),
            "solids[4].half_extents[1]",
        ),
        (
            Box::new(|s| s.solids[2].half_extents[0] = f32::INFINITY),
            "solids[2].half_extents[0]",
        ),
        (
            Box::new(|s| s.solids[1].center[2] = f32::NAN),
            "solids[1].center[2]",
        ),
        (Box::new(|s| s.solids[3].yaw = f32::NAN), "solids[3].yaw"),
        (
            Box::new(|s| s.solids[3].instance = 99),
            "solids[3].instance",
        ),
        (
            Box::new(|s| s.solids[4].class = SemanticClass::Bed),
            "solids[4].class",
        ),
        (Box::new(|s| s.instances[2].id = 1), "instances[2].id"),
        (
            Box::new(|s| s.instances[4].room = Some(9)),
            "instances[4].room",
        ),
        (
            Box::new(|s| {
                s.instances.push(l2m_world::Instance {
                    id: 50,
                    class: SemanticClass::Plant,
                    room: None,
                })
            }),
            "instances[5]",
        ),
        (
            Box::new(|s| s.rooms[0].max[0] = s.rooms[0].min[0]),
            "rooms[0].max[0]",
        ),
        (
            Box::new(|s| s.rooms[0].min[1] = f32::NAN),
            "rooms[0].min[1]",
        ),
    ];
    for (k, (edit, field)) in cases.iter().enumerate() {
        let mut s = base.clone();
        edit(&mut s);
        let e = s.validate().unwrap_err();
        assert_eq!(field_of(&e), *field, "case {k}: {e}");
        assert!(e.to_string().contains(field), "{e}");
    }
    // Doors.
    let two = SceneBuilder::new("two")
        .room(RoomKind::Kitchen, [0.0, 0.0], [3.0, 3.0])
        .room(RoomKind::DiningRoom, [3.1, 0.0], [6.0, 3.0])
        .door([0, 1], [3.05, 1.5], 0.9, 0.1, std::f32::consts::FRAC_PI_2)
        .walls(0.1)
        .build();
    let mut s = two.clone();
    s.doors[0].rooms[1] = 5;
    assert_eq!(field_of(&s.validate().unwrap_err()), "doors[0].rooms[1]");
    let mut s = two.clone();
    s.doors[0].width = 0.0;
    assert_eq!(field_of(&s.validate().unwrap_err()), "doors[0].width");
    let mut s = two.clone();
    s.doors.push(s.doors[0].clone());
    assert_eq!(field_of(&s.validate().unwrap_err()), "doors[1].id");
    let mut s = two.clone();
    s.rooms[1].id = 0;
    assert_eq!(field_of(&s.validate().unwrap_err()), "rooms[1].id");
    let mut s = two;
    s.doors[0].rooms = [1, 1];
    assert_eq!(field_of(&s.validate().unwrap_err()), "doors[0].rooms");
}

#[test]
fn parse_errors_name_the_field() {
    let good = hand_built::box_room().to_json_string();
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["solids"][2]["half_extents"][1] = serde_json::json!("wide");
    let e = Scene::from_json_str(&v.to_string(), "f.json").unwrap_err();
    assert!(matches!(e, SceneError::Parse { .. }));
    assert_eq!(field_of(&e), "solids[2].half_extents[1]", "{e}");
    assert!(e.to_string().starts_with("f.json: "), "{e}");

    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["solids"][0]["class"] = serde_json::json!("spaceship");
    let e = Scene::from_json_str(&v.to_string(), "f.json").unwrap_err();
    assert_eq!(field_of(&e), "solids[0].class", "{e}");

    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["rooms"][0]["kind"] = serde_json::json!("garage");
    let e = Scene::from_json_str(&v.to_string(), "f.json").unwrap_err();
    assert_eq!(field_of(&e), "rooms[0].kind", "{e}");

    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v.as_object_mut().unwrap().remove("rooms");
    let e = Scene::from_json_str(&v.to_string(), "f.json").unwrap_err();
    assert!(e.to_string().contains("missing field `rooms`"), "{e}");

    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["solids"][1].as_object_mut().unwrap().remove("yaw");
    let e = Scene::from_json_str(&v.to_string(), "f.json").unwrap_err();
    assert_eq!(field_of(&e), "solids[1]", "{e}");
    assert!(e.to_string().contains("missing field `yaw`"), "{e}");

    // Valid JSON, invalid value: the validator names it.
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["solids"][4]["half_extents"][0] = serde_json::json!(0.0);
    let e = Scene::from_json_str(&v.to_string(), "f.json").unwrap_err();
    assert_eq!(field_of(&e), "solids[4].half_extents[0]", "{e}");
}

#[test]
fn truncated_and_missing_files_fail_cleanly() {
    let dir = temp_dir("bad");
    let s = hand_built::l_corridor();
    let text = s.to_json_string();
    let p = dir.join("cut.json");
    std::fs::write(&p, &text[..text.len() / 2]).unwrap();
    let e = Scene::load(&p).unwrap_err();
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert!(e.to_string().contains("cut.json"), "{e}");
    assert!(e.to_string().contains("EOF"), "{e}");

    let gz = dir.join("s.json.gz");
    s.save(&gz).unwrap();
    let bytes = std::fs::read(&gz).unwrap();
    let cut = dir.join("cut.json.gz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Scene::load(&cut).unwrap_err();
    assert!(e.to_string().contains("cut.json.gz"), "{e}");

    let e = Scene::load(dir.join("absent.json")).unwrap_err();
    assert!(matches!(e, SceneError::Io { .. }), "{e}");
    assert!(e.to_string().contains("absent.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

// --- the default sets -----------------------------------------------------------

#[test]
fn default_sets_are_valid_and_sized() {
    assert_eq!(default_scenes().len(), 240);
    let names: Vec<String> = default_scenes().iter().map(|s| s.name.clone()).collect();
    let mut expected = default_scene_names(Split::Train);
    expected.extend(default_scene_names(Split::Val));
    assert_eq!(names, expected);
    for s in default_scenes() {
        s.validate().unwrap();
        assert_eq!(s.format_version, 2, "{}", s.name);
        let rooms = s
            .rooms
            .iter()
            .filter(|r| r.kind != RoomKind::Hallway)
            .count();
        assert!((3..=14).contains(&rooms), "{} has {rooms} rooms", s.name);
        let (lo, hi) = s.bounds();
        assert!(
            hi.x - lo.x <= 40.0 && hi.y - lo.y <= 40.0,
            "{} is {:?}",
            s.name,
            hi - lo
        );
        // Every room has a door, except the rooms of an open plan (living
        // room, kitchen, dining room), which may join through open walls;
        // reachability is checked below.
        every_room_has_a_door(
            s,
            &[
                RoomKind::LivingRoom,
                RoomKind::Kitchen,
                RoomKind::DiningRoom,
            ],
        );
    }
}

fn every_room_has_a_door(s: &Scene, open_plan: &[RoomKind]) {
    for r in &s.rooms {
        assert!(
            open_plan.contains(&r.kind) || s.doors.iter().any(|d| d.rooms.contains(&r.id)),
            "{} room {} ({:?}) has no door",
            s.name,
            r.id,
            r.kind
        );
    }
}

#[test]
fn world_v1_sets_are_valid_and_sized() {
    assert_eq!(v1_scenes().len(), 67);
    for s in v1_scenes() {
        s.validate().unwrap();
        assert!((3..=10).contains(&s.rooms.len()), "{}", s.name);
        let (lo, hi) = s.bounds();
        assert!(
            hi.x - lo.x <= 25.0 && hi.y - lo.y <= 25.0,
            "{} is {:?}",
            s.name,
            hi - lo
        );
        for r in &s.rooms {
            let (w, h) = (r.max[0] - r.min[0], r.max[1] - r.min[1]);
            let (a, b) = (w.min(h), w.max(h));
            if r.kind == RoomKind::Hallway {
                assert!((1.15..=1.65).contains(&a), "{} hallway {a}", s.name);
            } else {
                assert!(
                    a >= 2.49 && b <= 6.01,
                    "{} room {} is {w} x {h}",
                    s.name,
                    r.id
                );
            }
        }
        every_room_has_a_door(s, &[]);
        let kinds: BTreeSet<RoomKind> = s.rooms.iter().map(|r| r.kind).collect();
        assert!(kinds.contains(&RoomKind::LivingRoom) && kinds.contains(&RoomKind::Bathroom));
        assert!(kinds.contains(&RoomKind::Bedroom), "{}", s.name);
    }
}

#[test]
fn every_goal_category_appears_in_world_v1_validation() {
    let mut union = BTreeSet::new();
    let mut complete = 0;
    for s in v1_val_scenes() {
        let c = s.categories_present();
        if c.len() == GoalCategory::ALL.len() {
            complete += 1;
        }
        union.extend(c);
    }
    assert_eq!(union.len(), 11, "{union:?}");
    assert!(
        complete >= 9,
        "only {complete} of 11 val houses have every category"
    );
}

#[test]
fn at_least_twenty_classes_appear() {
    let mut classes = BTreeSet::new();
    for s in checked_scenes() {
        classes.extend(s.classes_present());
    }
    assert!(
        classes.len() >= 20,
        "{} classes: {classes:?}",
        classes.len()
    );
    for c in [
        SemanticClass::Stool,
        SemanticClass::Seating,
        SemanticClass::Clothes,
        SemanticClass::GymEquipment,
        SemanticClass::Other,
        SemanticClass::Towel,
        SemanticClass::Picture,
        SemanticClass::Door,
        SemanticClass::Structure,
    ] {
        assert!(classes.contains(&c), "{c:?} missing");
    }
}

#[test]
fn every_room_is_reachable_by_the_agent() {
    for s in checked_scenes() {
        for (r, (reached, free)) in reachability(s, 0.18).into_iter().enumerate() {
            assert!(reached > 0, "{}: room {r} not reachable", s.name);
            // Nearly all of a room's navigable floor is one region.
            assert!(
                reached * 10 >= free * 8,
                "{}: room {r}: {reached} of {free} cells reached",
                s.name
            );
        }
    }
}

#[test]
fn objects_stay_in_their_rooms_and_out_of_walls() {
    for s in checked_scenes() {
        let walls: Vec<&Solid> = s
            .solids
            .iter()
            .filter(|x| x.class == SemanticClass::Structure)
            .collect();
        for inst in &s.instances {
            let fixed = matches!(inst.class, SemanticClass::Structure | SemanticClass::Door);
            let Some(room) = inst.room else {
                assert!(fixed);
                continue;
            };
            // World v2 gives walls and door frames the room they face.
            if fixed {
                assert_eq!(s.format_version, 2, "{}", s.name);
                continue;
            }
            let r = s.room(room).unwrap();
            let rects = r.rects();
            for sol in s.solids_of_instance(inst.id) {
                for c in sol.footprint() {
                    assert!(
                        rects.iter().any(|(a, b)| c.x >= a.x - 1e-3
                            && c.x <= b.x + 1e-3
                            && c.y >= a.y - 1e-3
                            && c.y <= b.y + 1e-3),
                        "{}: {:?} {} pokes out of room {room}",
                        s.name,
                        inst.class,
                        inst.id
                    );
                }
                let (z0, z1) = sol.z_range();
                assert!(
                    z0 >= -1e-4 && z1 <= s.ceiling_height,
                    "{}: {z0}..{z1}",
                    s.name
                );
                for w in &walls {
                    assert!(
                        overlap_depth(sol, w) < 1e-3,
                        "{}: {:?} {} enters a wall",
                        s.name,
                        inst.class,
                        inst.id
                    );
                }
            }
        }
    }
}

#[test]
fn doors_are_open_and_framed() {
    for s in checked_scenes() {
        for d in &s.doors {
            let along = if d.yaw.abs() < 1e-3 { Vec2::X } else { Vec2::Y };
            let c = Vec2::from(d.center);
            // Points across the clear opening are in no solid below the lintel.
            for k in -4..=4 {
                let p = c + along * (k as f32 / 4.0) * (d.width / 2.0 - 0.01);
                for sol in &s.solids {
                    if sol.z_range().0 < 2.0 {
                        assert!(
                            footprint_distance(sol, p) > 0.0,
                            "{}: door {} blocked",
                            s.name,
                            d.id
                        );
                    }
                }
            }
            // The opening joins its two rooms.
            let across = Vec2::new(-along.y, along.x);
            // Nothing in the agent's height band stands in the approach.
            for sgn in [1.0f32, -1.0] {
                let p = c + across * sgn * (d.depth / 2.0 + 0.4);
                for sol in &s.solids {
                    let (z0, z1) = sol.z_range();
                    if z0 < 1.5 && z1 > 0.02 {
                        assert!(
                            footprint_distance(sol, p) >= 0.3,
                            "{}: {:?} of instance {} blocks door {}",
                            s.name,
                            sol.class,
                            sol.instance,
                            d.id
                        );
                    }
                }
            }
            let a = s.room_at(c + across * (d.depth / 2.0 + 0.05)).map(|r| r.id);
            let b = s.room_at(c - across * (d.depth / 2.0 + 0.05)).map(|r| r.id);
            let mut got = [a.unwrap(), b.unwrap()];
            got.sort();
            let mut want = d.rooms;
            want.sort();
            assert_eq!(got, want, "{} door {}", s.name, d.id);
        }
        let frames = s.instances_of(SemanticClass::Door).count();
        assert_eq!(frames, s.doors.len());
    }
}

#[test]
fn world_v1_furniture_follows_the_priors() {
    let mut sofa_tv = 0;
    let mut living = 0;
    for s in v1_scenes() {
        for r in &s.rooms {
            let classes: BTreeSet<SemanticClass> = s
                .instances
                .iter()
                .filter(|i| i.room == Some(r.id))
                .map(|i| i.class)
                .collect();
            match r.kind {
                RoomKind::Bathroom => {
                    assert!(
                        classes.contains(&SemanticClass::Toilet),
                        "{} room {}",
                        s.name,
                        r.id
                    );
                    assert!(
                        classes.contains(&SemanticClass::Sink),
                        "{} room {}",
                        s.name,
                        r.id
                    );
                    assert!(
                        classes.contains(&SemanticClass::Bathtub)
                            || classes.contains(&SemanticClass::Shower),
                        "{} room {}",
                        s.name,
                        r.id
                    );
                    // The toilet stands beside a sink: their centres are
                    // less than 1.3 m apart.
                    let centre = |c: SemanticClass| -> Vec<Vec2> {
                        s.instances
                            .iter()
                            .filter(|i| i.room == Some(r.id) && i.class == c)
                            .map(|i| {
                                let v: Vec<_> = s.solids_of_instance(i.id).collect();
                                v.iter()
                                    .map(|x| Vec2::new(x.center[0], x.center[1]))
                                    .sum::<Vec2>()
                                    / v.len() as f32
                            })
                            .collect()
                    };
                    let (t, k) = (centre(SemanticClass::Toilet), centre(SemanticClass::Sink));
                    assert!(
                        t.iter().any(|a| k.iter().any(|b| a.distance(*b) < 1.3)),
                        "{} room {}: toilet far from sink",
                        s.name,
                        r.id
                    );
                }
                RoomKind::Bedroom => {
                    assert!(
                        classes.contains(&SemanticClass::Bed),
                        "{} room {}",
                        s.name,
                        r.id
                    );
                }
                RoomKind::Kitchen => {
                    for c in [
                        SemanticClass::Counter,
                        SemanticClass::Cabinet,
                        SemanticClass::Appliances,
                    ] {
                        assert!(classes.contains(&c), "{} room {}: no {c:?}", s.name, r.id);
                    }
                }
                RoomKind::DiningRoom => {
                    assert!(
                        classes.contains(&SemanticClass::Table),
                        "{} room {}",
                        s.name,
                        r.id
                    );
                    let chairs = s
                        .instances
                        .iter()
                        .filter(|i| i.room == Some(r.id) && i.class == SemanticClass::Chair)
                        .count();
                    assert!(chairs >= 2, "{} room {}: {chairs} chairs", s.name, r.id);
                }
                RoomKind::LivingRoom => {
                    living += 1;
                    if classes.contains(&SemanticClass::Sofa)
                        && classes.contains(&SemanticClass::TvMonitor)
                    {
                        sofa_tv += 1;
                    }
                }
                _ => {}
            }
        }
        // Cushions rest on a sofa, a bed or an armchair: above the floor.
        for inst in s.instances_of(SemanticClass::Cushion) {
            for sol in s.solids_of_instance(inst.id) {
                assert!(sol.z_range().0 >= 0.4, "{}: cushion on the floor", s.name);
            }
        }
        // Pictures hang between 1.2 and 1.9 m.
        for inst in s.instances_of(SemanticClass::Picture) {
            for sol in s.solids_of_instance(inst.id) {
                let (z0, z1) = sol.z_range();
                assert!(
                    z0 >= 1.2 - 1e-4 && z1 <= 1.9 + 1e-4,
                    "{}: picture at {z0}..{z1}",
                    s.name
                );
            }
        }
        // Tables and chairs stand on legs: some of their boxes do not reach
        // the floor, so depth sees under them.
        for class in [SemanticClass::Table, SemanticClass::Chair] {
            for inst in s.instances_of(class) {
                let n = s.solids_of_instance(inst.id).count();
                assert!(n >= 4, "{}: {class:?} of {n} boxes", s.name);
            }
        }
    }
    assert_eq!(sofa_tv, living, "every living room has a sofa and a TV");
}

// --- hand-built scenes and the builder -------------------------------------------

fn in_structure(s: &Scene, p: Vec2) -> bool {
    s.solids
        .iter()
        .any(|x| x.class == SemanticClass::Structure && footprint_distance(x, p) == 0.0)
}

#[test]
fn hand_built_scenes_have_the_documented_geometry() {
    let s = hand_built::single_room(4.0, 3.0);
    let (lo, hi) = s.bounds();
    assert!(
        (lo - Vec2::new(-0.1, -0.1)).length() < 1e-5 && (hi - Vec2::new(4.1, 3.1)).length() < 1e-5
    );
    assert_eq!(s.room_at(Vec2::new(2.0, 1.0)).unwrap().id, 0);
    assert!(s.room_at(Vec2::new(5.0, 1.0)).is_none());
    assert!(in_structure(&s, Vec2::new(-0.05, 1.5)) && in_structure(&s, Vec2::new(4.05, 3.05)));
    assert!(!in_structure(&s, Vec2::new(3.95, 2.95)));

    let b = hand_built::box_room();
    let cab: Vec<_> = b.instances_of(SemanticClass::Cabinet).collect();
    assert_eq!(cab.len(), 1);
    assert_eq!(cab[0].id, 4);
    assert_eq!(cab[0].room, Some(0));
    let sol: Vec<_> = b.solids_of_instance(4).collect();
    assert_eq!(sol[0].center, [3.0, 2.0, 0.5]);

    let l = hand_built::l_corridor();
    assert!(!in_structure(&l, Vec2::new(4.5, 0.5)));
    assert!(!in_structure(&l, Vec2::new(4.5, 4.5)));
    assert!(in_structure(&l, Vec2::new(3.95, 3.0)));
    assert!(in_structure(&l, Vec2::new(2.0, 1.05)));
    assert!(in_structure(&l, Vec2::new(3.95, 1.05)));
    assert!(in_structure(&l, Vec2::new(5.05, 0.5)));
    for s in &l.solids {
        for r in &l.rooms {
            let inside = Solid {
                center: [
                    (r.min[0] + r.max[0]) / 2.0,
                    (r.min[1] + r.max[1]) / 2.0,
                    1.0,
                ],
                half_extents: [
                    (r.max[0] - r.min[0]) / 2.0 - 1e-3,
                    (r.max[1] - r.min[1]) / 2.0 - 1e-3,
                    1.0,
                ],
                yaw: 0.0,
                class: SemanticClass::Void,
                instance: 0,
                material: None,
            };
            assert!(
                overlap_depth(s, &inside) == 0.0,
                "a wall enters room {}",
                r.id
            );
        }
    }

    let u = hand_built::u_corridor();
    assert!(u.room_at(Vec2::new(2.5, 3.0)).is_none());
    assert!(in_structure(&u, Vec2::new(2.5, 1.05)));
    assert!(in_structure(&u, Vec2::new(1.05, 3.0)));
    assert!(in_structure(&u, Vec2::new(3.95, 3.0)));
    assert!(!in_structure(&u, Vec2::new(2.5, 0.5)));
    assert!(!in_structure(&u, Vec2::new(0.5, 4.9)));
    assert!(in_structure(&u, Vec2::new(0.5, 5.05)));
    let r = reachability(&u, 0.18);
    assert!(r.iter().all(|&(a, f)| a == f && a > 0));
}

#[test]
fn builder_cuts_door_gaps() {
    let s = SceneBuilder::new("two")
        .seed(9)
        .room(RoomKind::Kitchen, [0.0, 0.0], [3.0, 3.0])
        .room(RoomKind::DiningRoom, [3.1, 0.0], [6.0, 3.0])
        .door([0, 1], [3.05, 1.5], 0.9, 0.1, std::f32::consts::FRAC_PI_2)
        .walls(0.1)
        .solid(SemanticClass::Table, [4.5, 1.5, 0.4], [0.5, 0.4, 0.4], 0.3)
        .build();
    assert_eq!(s.seed, 9);
    assert!(!in_structure(&s, Vec2::new(3.05, 1.5)));
    assert!(!in_structure(&s, Vec2::new(3.05, 1.9)));
    assert!(in_structure(&s, Vec2::new(3.05, 2.0)));
    assert!(in_structure(&s, Vec2::new(3.05, 0.5)));
    // The shared wall is one box per side of the door, not duplicated.
    let shared: Vec<_> = s
        .solids
        .iter()
        .filter(|x| x.class == SemanticClass::Structure && (x.center[0] - 3.05).abs() < 1e-4)
        .collect();
    assert_eq!(shared.len(), 2);
    assert_eq!(
        s.instances_of(SemanticClass::Table).next().unwrap().room,
        Some(1)
    );
    let r = reachability(&s, 0.18);
    assert!(r[1].0 > 0, "the door joins the rooms");
    // Without the door the second room is cut off.
    let closed = SceneBuilder::new("closed")
        .room(RoomKind::Kitchen, [0.0, 0.0], [3.0, 3.0])
        .room(RoomKind::DiningRoom, [3.1, 0.0], [6.0, 3.0])
        .walls(0.1)
        .build();
    assert_eq!(reachability(&closed, 0.18)[1].0, 0);
    assert!(SceneBuilder::new("").try_build().is_err());
}

#[test]
fn the_documented_example_is_a_valid_scene() {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/formats.md"
    ))
    .unwrap();
    let section = &doc[doc.find("## Scene files").expect("a Scene files section")..];
    let start = section.find("```json\n").expect("a json example") + 8;
    let end = start + section[start..].find("```").unwrap();
    let s = Scene::from_json_str(&section[start..end], "docs/formats.md").unwrap();
    assert_eq!(s.name, "example");
    assert_eq!(
        s.room_at(Vec2::new(4.5, 1.5)).unwrap().kind,
        RoomKind::DiningRoom
    );
    // The messages quoted in the document are the real ones.
    let mut v: serde_json::Value = serde_json::to_value(hand_built::box_room()).unwrap();
    v["solids"][1].as_object_mut().unwrap().remove("yaw");
    let e = Scene::from_json_str(&v.to_string(), "f.json")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(
            "f.json: invalid scene JSON at `solids[1]`: missing field `yaw` at line 1 column"
        ),
        "{e}"
    );
    let mut b = hand_built::box_room();
    b.solids.extend(std::iter::repeat_n(b.solids[0].clone(), 8));
    b.solids[12].half_extents[1] = -0.5;
    let e = b.validate().unwrap_err().to_string();
    assert_eq!(
        e,
        "<memory>: field `solids[12].half_extents[1]`: must be finite and positive, got -0.5"
    );
}

#[test]
fn houses_from_other_seeds_stay_connected() {
    let cfg = HouseConfig::default();
    for seed in 1000..1016u64 {
        let s = generate_house("extra", seed, &cfg);
        s.validate().unwrap();
        for (r, (reached, free)) in reachability(&s, 0.18).into_iter().enumerate() {
            assert!(
                reached > 0 && reached * 10 >= free * 8,
                "seed {seed} room {r}: {reached} of {free}"
            );
        }
    }
}

#[test]
fn world_v2_objects_do_not_intersect() {
    for s in default_scenes() {
        let movable: Vec<&Solid> = s
            .solids
            .iter()
            .filter(|x| !matches!(x.class, SemanticClass::Structure | SemanticClass::Door))
            .collect();
        for (i, a) in movable.iter().enumerate() {
            let (a0, a1) = a.z_range();
            for b in &movable[i + 1..] {
                if a.instance == b.instance {
                    continue;
                }
                let (b0, b1) = b.z_range();
                if a0 >= b1 - 1e-3 || b0 >= a1 - 1e-3 {
                    continue;
                }
                assert!(
                    overlap_depth(a, b) < 1e-3,
                    "{}: {:?} {} intersects {:?} {}",
                    s.name,
                    a.class,
                    a.instance,
                    b.class,
                    b.instance
                );
            }
        }
    }
}

/// WORLD.md's targets for version 2, measured on the generated validation
/// set and 60 training houses (the full sets are `world-stats`' job).
#[test]
fn world_v2_meets_the_world_md_targets() {
    use l2m_world::stats::world_stats;
    let val = world_stats(default_val_scenes());
    let train = world_stats(default_train_scenes());
    for st in [&val, &train] {
        assert!((7.0..=9.0).contains(&st.rooms.mean), "{:?}", st.rooms);
        assert!(
            st.rooms.min >= 3.0 && st.rooms.max <= 14.0,
            "{:?}",
            st.rooms
        );
        assert!(
            (120.0..=180.0).contains(&st.area_m2.mean),
            "{:?}",
            st.area_m2
        );
        assert!(
            st.area_m2.min >= 50.0 && st.area_m2.max <= 300.0,
            "{:?}",
            st.area_m2
        );
        assert!(st.objects.mean >= 120.0, "{:?}", st.objects);
        assert!(st.deterministic.is_empty(), "{:?}", st.deterministic);
        assert!(st.non_rect_room_share > 0.1, "{}", st.non_rect_room_share);
    }
    let close = |a: f32, b: f32| (a - b).abs() <= 0.1 * a.max(b);
    assert!(close(val.rooms.mean, train.rooms.mean));
    assert!(close(val.area_m2.mean, train.area_m2.mean));
    assert!(close(val.objects.mean, train.objects.mean));
    // Every goal category occurs in the validation houses, and each one
    // that is not usual everywhere also occurs outside its usual kinds.
    let cats: BTreeSet<GoalCategory> = default_val_scenes()
        .iter()
        .flat_map(|s| s.categories_present())
        .collect();
    assert_eq!(cats.len(), GoalCategory::ALL.len());
    for (c, n) in &val.atypical {
        let usual_everywhere = val
            .presence
            .values()
            .all(|m| m.get(c).is_some_and(|x| x.share >= l2m_world::stats::USUAL));
        assert!(usual_everywhere || *n > 0, "{c:?} never atypical");
    }
}

#[test]
fn world_v2_houses_are_reproducible_and_round_trip() {
    let a = l2m_world::sets::generate_world_scene(World::V2, Split::Val, 5);
    let b = l2m_world::sets::generate_world_scene(World::V2, Split::Val, 5);
    assert_eq!(a, b);
    assert_eq!(a.format_version, 2);
    let dir = temp_dir("v2");
    let p = dir.join("v2.json.gz");
    a.save(&p).unwrap();
    assert_eq!(Scene::load(&p).unwrap(), a);
    // A format-1 file may not carry materials.
    let mut bad = a.clone();
    bad.format_version = 1;
    let e = bad.validate().unwrap_err();
    assert!(e.to_string().contains("format_version"), "{e}");
    // A material index out of range is named.
    let mut bad = a.clone();
    bad.solids[3].material = Some(10_000);
    assert_eq!(field_of(&bad.validate().unwrap_err()), "solids[3].material");
    let mut bad = a;
    bad.rooms[0].parts.push([-50.0, -50.0, -49.0, -49.0]);
    assert!(field_of(&bad.validate().unwrap_err()).starts_with("rooms[0].parts["));
}

#[test]
fn huge_scenes_are_refused_before_anything_is_allocated() {
    let mut s = hand_built::box_room();
    s.rooms[0].max[0] = 1e5;
    let e = s.validate().unwrap_err();
    assert!(e.to_string().contains("250 m"), "{e}");
    assert_eq!(field_of(&e), "rooms[0]");
    let mut s = hand_built::box_room();
    s.ceiling_height = 1e6;
    assert_eq!(field_of(&s.validate().unwrap_err()), "ceiling_height");
}
