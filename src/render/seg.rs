//! Segmentation ids. They depend only on what a thing is, never on geom order, so the same
//! object has the same id in every frame, run and dataset.

/// Nothing drawn.
pub const BACKGROUND: u16 = 0;
/// The table.
pub const TABLE: u16 = 1;
/// The floor.
pub const FLOOR: u16 = 2;
/// Other static fixtures (the robot's pedestal).
pub const FIXTURE: u16 = 3;
/// First robot link; link `k` (arm base = 0, then arm links and hand bodies in model order)
/// has id `ROBOT_FIRST + k`.
pub const ROBOT_FIRST: u16 = 10;
/// First object; object instance `i` (scenario order) has id `OBJECT_FIRST + i`.
pub const OBJECT_FIRST: u16 = 100;

/// The id of object instance `i`.
pub fn object_id(i: usize) -> u16 {
    OBJECT_FIRST + i as u16
}

/// The object instance an id denotes, if any.
pub fn object_index(id: u16) -> Option<usize> {
    (id >= OBJECT_FIRST).then(|| (id - OBJECT_FIRST) as usize)
}
