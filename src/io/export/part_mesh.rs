//! Reading a part's mesh file (OBJ, through [`crate::io::obj`]).

use crate::error::Result;
use crate::geom::Mesh;
use std::path::Path;

/// Reads a part mesh (OBJ): all groups of the file merged into one mesh. Errors name the file
/// and line.
pub fn load_part_mesh(path: &Path) -> Result<Mesh> {
    let mut mesh = Mesh::default();
    for group in crate::io::obj::read_obj(path)? {
        mesh.append(&group.mesh);
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_are_merged_and_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("two.obj");
        std::fs::write(
            &p,
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\ng a\nf 1 2 3\ng b\nf 1 3 4\n",
        )
        .unwrap();
        let m = load_part_mesh(&p).unwrap();
        assert_eq!(m.triangles.len(), 2);
        assert!(m.validate().is_ok());
        std::fs::write(&p, "v 0 0 0\nf 1 2 3\n").unwrap();
        let e = load_part_mesh(&p).unwrap_err().to_string();
        assert!(e.contains("two.obj") && e.contains("line 2"), "{e}");
    }
}
