//! The scenarios shipped in `scenarios/`, planar and spatial, and the arms they name,
//! built into every binary; and how to tell a spatial scenario's text from a planar one.

/// The planar scenarios shipped in `scenarios/`.
const PLANAR: &[(&str, &str)] = &[
    ("wrap", include_str!("../../scenarios/wrap.toml")),
    ("two-obstacles", include_str!("../../scenarios/two-obstacles.toml")),
    ("moving-obstacle", include_str!("../../scenarios/moving-obstacle.toml")),
    ("rectangle", include_str!("../../scenarios/rectangle.toml")),
    ("closing-disks", include_str!("../../scenarios/closing-disks.toml")),
    ("outside-obstacles", include_str!("../../scenarios/outside-obstacles.toml")),
    ("wrap-oriented", include_str!("../../scenarios/wrap-oriented.toml")),
    ("elbow", include_str!("../../scenarios/elbow.toml")),
    ("limits", include_str!("../../scenarios/limits.toml")),
    ("paper-exact/wrap", include_str!("../../scenarios/paper-exact/wrap.toml")),
    ("paper-exact/two-obstacles", include_str!("../../scenarios/paper-exact/two-obstacles.toml")),
    ("paper-exact/moving-obstacle", include_str!("../../scenarios/paper-exact/moving-obstacle.toml")),
    ("paper-exact/rectangle", include_str!("../../scenarios/paper-exact/rectangle.toml")),
];

/// Names [`crate::scenario::Scenario::resolve`] accepts besides file paths.
pub fn builtin_names() -> Vec<&'static str> {
    PLANAR.iter().map(|(n, _)| *n).collect()
}

/// The spatial scenarios shipped in `scenarios/`.
const SPATIAL: &[(&str, &str)] = &[
    ("panda-wrap", include_str!("../../scenarios/panda-wrap.toml")),
    ("panda-sweep", include_str!("../../scenarios/panda-sweep.toml")),
    ("panda-gap", include_str!("../../scenarios/panda-gap.toml")),
    ("panda-block", include_str!("../../scenarios/panda-block.toml")),
    ("panda-elbow", include_str!("../../scenarios/panda-elbow.toml")),
];

/// The URDFs the shipped spatial scenarios name, by the path they name them with.
const ARMS: &[(&str, &str)] = &[("arms/panda.urdf", include_str!("../../scenarios/arms/panda.urdf"))];

/// Names [`crate::spatial_scenario::SpatialScenario::resolve`] accepts besides file paths.
pub fn builtin_spatial_names() -> Vec<&'static str> {
    SPATIAL.iter().map(|(n, _)| *n).collect()
}

/// The text of a shipped planar scenario.
pub(crate) fn planar_text(name: &str) -> Option<&'static str> {
    PLANAR.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The text of a shipped spatial scenario.
pub(crate) fn spatial_text(name: &str) -> Option<&'static str> {
    SPATIAL.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The text of a shipped arm's URDF, by the path its scenarios name it with.
pub(crate) fn arm_urdf(path: &str) -> Option<String> {
    ARMS.iter().find(|(p, _)| *p == path).map(|(_, t)| t.to_string())
}

/// Whether a scenario's text describes a spatial arm (its `[arm]` names a URDF).
pub(crate) fn is_spatial_text(text: &str) -> bool {
    let value: Result<toml::Table, _> = toml::from_str(text);
    value.ok().and_then(|t| t.get("arm")?.get("urdf").cloned()).is_some()
}
