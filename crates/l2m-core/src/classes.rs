//! Class vocabularies of the reference (`L2M-REFERENCE.md` section 2).

use serde::{Deserialize, Serialize};

/// Number of occupancy classes.
pub const NUM_OCCUPANCY: usize = 3;
/// Number of semantic classes.
pub const NUM_SEMANTIC: usize = 27;

/// The 3 occupancy classes: 0 void/unknown, 1 occupied, 2 free.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum OccupancyClass {
    /// Unknown or outside the house.
    Void = 0,
    /// An obstacle within the agent's height band.
    Occupied = 1,
    /// Navigable floor.
    Free = 2,
}

impl OccupancyClass {
    /// All classes in index order.
    pub const ALL: [OccupancyClass; 3] = [Self::Void, Self::Occupied, Self::Free];
    /// Class index (0..3).
    pub fn index(self) -> usize {
        self as usize
    }
    /// Class name as in the reference.
    pub fn name(self) -> &'static str {
        ["void", "occupied", "free"][self as usize]
    }
}

macro_rules! semantic_classes {
    ($( $idx:literal $variant:ident $name:literal ),* $(,)?) => {
        /// The 27 semantic classes with the reference indices (section 2.2).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[repr(u8)]
        pub enum SemanticClass {
            $(
                #[doc = $name]
                #[serde(rename = $name)]
                $variant = $idx,
            )*
        }

        impl SemanticClass {
            /// All 27 classes in index order.
            pub const ALL: [SemanticClass; NUM_SEMANTIC] = [$(Self::$variant),*];

            /// The reference name (`"tv_monitor"`, `"free-space"`, ...).
            pub fn name(self) -> &'static str {
                match self { $(Self::$variant => $name,)* }
            }
        }
    };
}

semantic_classes! {
    0 Void "void",
    1 Chair "chair",
    2 Door "door",
    3 Table "table",
    4 Cushion "cushion",
    5 Sofa "sofa",
    6 Bed "bed",
    7 Plant "plant",
    8 Sink "sink",
    9 Toilet "toilet",
    10 TvMonitor "tv_monitor",
    11 Shower "shower",
    12 Bathtub "bathtub",
    13 Counter "counter",
    14 Appliances "appliances",
    15 Structure "structure",
    16 Other "other",
    17 FreeSpace "free-space",
    18 Picture "picture",
    19 Cabinet "cabinet",
    20 ChestOfDrawers "chest_of_drawers",
    21 Stool "stool",
    22 Towel "towel",
    23 Fireplace "fireplace",
    24 GymEquipment "gym_equipment",
    25 Seating "seating",
    26 Clothes "clothes",
}

impl SemanticClass {
    /// Class index (0..27).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The class with this index, if it is below 27.
    pub fn from_index(index: usize) -> Option<Self> {
        Self::ALL.get(index).copied()
    }

    /// The class with this reference name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// The occupancy class a solid of this class produces within the agent's
    /// height band (section 2.3): void stays void, floor is free, the rest is
    /// occupied.
    pub fn occupancy(self) -> OccupancyClass {
        match self {
            Self::Void => OccupancyClass::Void,
            Self::FreeSpace => OccupancyClass::Free,
            _ => OccupancyClass::Occupied,
        }
    }
}

/// All 27 class names in index order.
pub fn semantic_names() -> [&'static str; NUM_SEMANTIC] {
    SemanticClass::ALL.map(SemanticClass::name)
}

/// The mpcat40 to 27-class map of section 2.3, indexed by `mpcat40 + 1` (so
/// that the unlabelled `-1` is entry 0).
pub const MPCAT40_TO_27: [u8; 42] = [
    0, // -1 unlabelled
    0, 15, 17, 1, 2, 3, 18, 19, 4, 15, // 0..=9
    5, 6, 16, 20, 7, 8, 17, 17, 9, 21, // 10..=19
    22, 16, 10, 11, 15, 12, 13, 23, 16, 16, // 20..=29
    16, 16, 16, 24, 25, 16, 16, 14, 26, 16, // 30..=39
    16, // 40 misc
];

/// Maps an mpcat40 index (`-1..=40`) to the 27-class index; negatives map to
/// void as in the reference.
pub fn mpcat40_to_semantic(mpcat40: i32) -> Option<SemanticClass> {
    let i = mpcat40.max(-1) + 1;
    MPCAT40_TO_27
        .get(i as usize)
        .and_then(|&c| SemanticClass::from_index(c as usize))
}

/// The 11 ObjectNav goal categories (section 2.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalCategory {
    /// chair (1)
    Chair,
    /// table (3)
    Table,
    /// cushion (4)
    Cushion,
    /// sofa (5)
    Sofa,
    /// bed (6)
    Bed,
    /// counter (13)
    Counter,
    /// plant (7)
    Plant,
    /// toilet (9)
    Toilet,
    /// tv_monitor (10)
    TvMonitor,
    /// cabinet (19)
    Cabinet,
    /// fireplace (23)
    Fireplace,
}

impl GoalCategory {
    /// All 11 categories, in the order of the reference table.
    pub const ALL: [GoalCategory; 11] = [
        Self::Chair,
        Self::Table,
        Self::Cushion,
        Self::Sofa,
        Self::Bed,
        Self::Counter,
        Self::Plant,
        Self::Toilet,
        Self::TvMonitor,
        Self::Cabinet,
        Self::Fireplace,
    ];

    /// The semantic class of this category.
    pub fn semantic(self) -> SemanticClass {
        use SemanticClass as S;
        match self {
            Self::Chair => S::Chair,
            Self::Table => S::Table,
            Self::Cushion => S::Cushion,
            Self::Sofa => S::Sofa,
            Self::Bed => S::Bed,
            Self::Counter => S::Counter,
            Self::Plant => S::Plant,
            Self::Toilet => S::Toilet,
            Self::TvMonitor => S::TvMonitor,
            Self::Cabinet => S::Cabinet,
            Self::Fireplace => S::Fireplace,
        }
    }

    /// The category name used in episode files (the semantic class name).
    pub fn name(self) -> &'static str {
        self.semantic().name()
    }

    /// The category with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// The category's task id (its position in [`GoalCategory::ALL`]).
    pub fn task_id(self) -> usize {
        Self::ALL.iter().position(|&c| c == self).unwrap_or(0)
    }
}

/// A fixed display palette for the 27 semantic classes (RGB), used for
/// colourised label images and map plots. Void is black, free-space light
/// grey, structure dark grey; object classes get distinct saturated colours.
pub const SEMANTIC_PALETTE: [[u8; 3]; NUM_SEMANTIC] = [
    [0, 0, 0],       // void
    [230, 25, 75],   // chair
    [170, 110, 40],  // door
    [255, 225, 25],  // table
    [245, 130, 48],  // cushion
    [145, 30, 180],  // sofa
    [70, 240, 240],  // bed
    [60, 180, 75],   // plant
    [0, 130, 200],   // sink
    [240, 50, 230],  // toilet
    [210, 245, 60],  // tv_monitor
    [0, 128, 128],   // shower
    [220, 190, 255], // bathtub
    [128, 0, 0],     // counter
    [170, 255, 195], // appliances
    [80, 80, 80],    // structure
    [128, 128, 0],   // other
    [200, 200, 200], // free-space
    [255, 215, 180], // picture
    [0, 0, 128],     // cabinet
    [255, 250, 200], // chest_of_drawers
    [250, 190, 212], // stool
    [100, 149, 237], // towel
    [255, 69, 0],    // fireplace
    [47, 79, 79],    // gym_equipment
    [154, 205, 50],  // seating
    [186, 85, 211],  // clothes
];

/// Occupancy display colours: void black, occupied dark grey, free light grey.
pub const OCCUPANCY_PALETTE: [[u8; 3]; NUM_OCCUPANCY] = [[0, 0, 0], [60, 60, 60], [220, 220, 220]];

/// The 9 semantic classes used for map metrics (section 2.5).
pub const METRIC_CLASSES: [SemanticClass; 9] = [
    SemanticClass::Void,
    SemanticClass::Chair,
    SemanticClass::Table,
    SemanticClass::Cushion,
    SemanticClass::Sofa,
    SemanticClass::Bed,
    SemanticClass::Counter,
    SemanticClass::Structure,
    SemanticClass::FreeSpace,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn semantic_indices_match_the_reference_table() {
        assert_eq!(SemanticClass::ALL.len(), 27);
        for (i, c) in SemanticClass::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(SemanticClass::from_name(c.name()), Some(*c));
        }
        assert_eq!(SemanticClass::TvMonitor.index(), 10);
        assert_eq!(SemanticClass::Structure.index(), 15);
        assert_eq!(SemanticClass::FreeSpace.name(), "free-space");
        assert_eq!(SemanticClass::Clothes.index(), 26);
    }

    #[test]
    fn goal_categories_map_to_reference_indices() {
        let idx: Vec<usize> = GoalCategory::ALL
            .iter()
            .map(|c| c.semantic().index())
            .collect();
        assert_eq!(idx, vec![1, 3, 4, 5, 6, 13, 7, 9, 10, 19, 23]);
        assert_eq!(
            GoalCategory::from_name("tv_monitor"),
            Some(GoalCategory::TvMonitor)
        );
    }

    #[test]
    fn mpcat40_mapping_spot_checks() {
        assert_eq!(mpcat40_to_semantic(-1), Some(SemanticClass::Void));
        assert_eq!(mpcat40_to_semantic(1), Some(SemanticClass::Structure));
        assert_eq!(mpcat40_to_semantic(2), Some(SemanticClass::FreeSpace));
        assert_eq!(mpcat40_to_semantic(22), Some(SemanticClass::TvMonitor));
        assert_eq!(mpcat40_to_semantic(27), Some(SemanticClass::Fireplace));
        assert_eq!(mpcat40_to_semantic(37), Some(SemanticClass::Appliances));
        assert_eq!(mpcat40_to_semantic(40), Some(SemanticClass::Other));
        assert_eq!(mpcat40_to_semantic(41), None);
    }

    #[test]
    fn serde_uses_reference_names() {
        let s = serde_json::to_string(&SemanticClass::FreeSpace).unwrap();
        assert_eq!(s, "\"free-space\"");
        let c: SemanticClass = serde_json::from_str("\"chest_of_drawers\"").unwrap();
        assert_eq!(c, SemanticClass::ChestOfDrawers);
    }
}
