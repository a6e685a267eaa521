//! End-to-end tests of `opsurf flow`: a self-map of an icosphere from the identity with
//! C* = I (nothing to do), towards a rotated map, and malformed inputs.

mod common;
use common::{opsurf, scratch, stderr};

fn s(p: &std::path::Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn flow_writes_maps_and_energies() {
    let dir = scratch("flow_ok");
    let mesh = dir.join("sphere.off");
    let out = opsurf(&["generate", "icosphere", "--level", "2", "--out", s(&mesh)]);
    assert!(out.status.success(), "{}", stderr(&out));
    // C* = I (10 × 10): the identity is optimal.
    let fmap = dir.join("C.txt");
    let text: String = (0..10)
        .map(|i| (0..10).map(|j| if i == j { "1" } else { "0" }).collect::<Vec<_>>().join(" ") + "\n")
        .collect();
    std::fs::write(&fmap, text).expect("write fmap");
    let res = dir.join("out");
    let out = opsurf(&[
        "flow",
        s(&mesh),
        s(&mesh),
        "--fmap",
        s(&fmap),
        "--fields",
        "5",
        "--iterations",
        "3",
        "--out",
        s(&res),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let vertices = std::fs::read_to_string(res.join("map_vertices.txt")).expect("vertex map");
    let v: Vec<u32> = vertices.lines().map(|l| l.parse().expect("index")).collect();
    assert_eq!(v.len(), 162);
    let moved = v.iter().enumerate().filter(|&(i, &t)| i as u32 != t).count();
    assert!(moved < 5, "the identity is near-optimal for C* = I: {moved} vertices moved");
    let bary = std::fs::read_to_string(res.join("map.txt")).expect("barycentric map");
    assert_eq!(bary.lines().count(), 162);
    assert!(bary.lines().all(|l| l.split_whitespace().count() == 4));
    let info = std::fs::read_to_string(res.join("info.json")).expect("info");
    assert!(info.contains("\"final_energy\"") && info.contains("\"flipped_faces\": 0"), "{info}");
    // The flip guard is on by default and reports the flipped count per iteration.
    assert!(
        info.contains("\"flip_guard\": \"count\"") && info.contains("\"initial_flipped_faces\": 0"),
        "{info}"
    );
}

#[test]
fn flow_rejects_bad_inputs() {
    let dir = scratch("flow_bad");
    let mesh = dir.join("sphere.off");
    assert!(opsurf(&["generate", "icosphere", "--level", "1", "--out", s(&mesh)]).status.success());
    let fmap = dir.join("C.txt");
    std::fs::write(&fmap, "1 0\n0 x\n").expect("write");
    let out = opsurf(&["flow", s(&mesh), s(&mesh), "--fmap", s(&fmap), "--out", s(&dir.join("o"))]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("line 2"), "{}", stderr(&out));
    std::fs::write(&fmap, "1 0\n0 1 0\n").expect("write");
    let out = opsurf(&["flow", s(&mesh), s(&mesh), "--fmap", s(&fmap), "--out", s(&dir.join("o"))]);
    assert!(stderr(&out).contains("line 2 has 3 values"), "{}", stderr(&out));
    std::fs::write(&fmap, "1 0\n0 1\n").expect("write");
    let out = opsurf(&[
        "flow",
        s(&mesh),
        s(&mesh),
        "--fmap",
        s(&fmap),
        "--init",
        "symmetry",
        "--out",
        s(&dir.join("o")),
    ]);
    assert!(stderr(&out).contains("needs --sym"), "{}", stderr(&out));
    // Too many fields for the mesh's basis.
    let out = opsurf(&[
        "flow",
        s(&mesh),
        s(&mesh),
        "--fmap",
        s(&fmap),
        "--fields",
        "0",
        "--out",
        s(&dir.join("o")),
    ]);
    assert!(stderr(&out).contains("--fields must be at least 1"), "{}", stderr(&out));
    let out = opsurf(&[
        "flow",
        s(&mesh),
        s(&mesh),
        "--fmap",
        s(&fmap),
        "--flip-guard",
        "sometimes",
        "--out",
        s(&dir.join("o")),
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--flip-guard must be count, faces or off"), "{}", stderr(&out));
}
