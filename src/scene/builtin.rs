//! The six built-in scenes of SPEC 6, as scene files (`builtin/NAME.toml`, compiled in). All
//! share a 64³ grid, spacing 1, cell 4. A scene file's first line is a comment that describes
//! it, which `isocast scenes` prints; a file without one does not compile.

pub struct Builtin {
    pub name: &'static str,
    pub about: &'static str,
    pub toml: &'static str,
}

impl Builtin {
    const fn new(name: &'static str, toml: &'static str) -> Builtin {
        Builtin {
            name,
            about: description(toml),
            toml,
        }
    }
}

/// The first line of a scene file without its `# `: the scene's description. Evaluated when
/// the registry is compiled, so a file that does not open with one is a build error.
pub(super) const fn description(toml: &'static str) -> &'static str {
    let b = toml.as_bytes();
    assert!(
        b.len() > 2 && b[0] == b'#' && b[1] == b' ',
        "a scene file opens with a comment that describes it"
    );
    let mut end = 2;
    while end < b.len() && b[end] != b'\n' {
        end += 1;
    }
    let (line, _) = b.split_at(end);
    let (_, text) = line.split_at(2);
    match std::str::from_utf8(text) {
        Ok(s) => s,
        Err(_) => panic!("a scene file is UTF-8"),
    }
}

pub fn find(name: &str) -> Option<&'static Builtin> {
    BUILTIN.iter().find(|b| b.name == name)
}

pub static BUILTIN: &[Builtin] = &[
    Builtin::new("sphere", include_str!("builtin/sphere.toml")),
    Builtin::new(
        "box-minus-sphere",
        include_str!("builtin/box-minus-sphere.toml"),
    ),
    Builtin::new(
        "drilled-blocks",
        include_str!("builtin/drilled-blocks.toml"),
    ),
    Builtin::new(
        "sphere-minus-cylinders",
        include_str!("builtin/sphere-minus-cylinders.toml"),
    ),
    Builtin::new("diagonal", include_str!("builtin/diagonal.toml")),
    Builtin::new("thin-sheet", include_str!("builtin/thin-sheet.toml")),
];

/// The scene `isocast render` draws when none is named.
pub const DEFAULT_SCENE: &str = "sphere-minus-cylinders";
