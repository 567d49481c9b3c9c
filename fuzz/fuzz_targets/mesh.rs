//! Any bytes as a mesh file: the first byte picks the format (PLY, OFF, OBJ, STL, each plain
//! or gzipped), the rest is the file. `TriMesh::read` returns a mesh or an error; a mesh read
//! has in-range indices and finite vertices.
#![no_main]

use isocast::field::mesh::TriMesh;
use libfuzzer_sys::fuzz_target;

mod scratch;

const EXTS: [&str; 8] = ["ply", "off", "obj", "stl", "ply.gz", "off.gz", "obj.gz", "stl.gz"];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, body)) = data.split_first() else {
        return;
    };
    let path = scratch::file(EXTS[pick as usize % EXTS.len()]);
    std::fs::write(&path, body).expect("the scratch file is written");
    if let Ok(m) = TriMesh::read(&path, 16 << 20) {
        let n = m.vertices.len() as u32;
        assert!(m.triangles.iter().flatten().all(|&i| i < n));
        assert!(m.vertices.iter().all(|v| v.is_finite()));
        assert!(!m.triangles.is_empty());
    }
});
