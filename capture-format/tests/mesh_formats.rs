//! Every mesh format loads a known box back into the internal z-up frame,
//! with glTF node transforms flattened and units detected.

mod mesh_fixtures;

use capture_format::ObjectMesh;
use capture_format::mesh::{MeshFormat, MeshOptions, MeshUnit, UnitSource, UpAxis, load_mesh};
use glam::{DMat4, DQuat, DVec3, Vec3};
use mesh_fixtures::*;

const LO: [f32; 3] = [-0.2, 0.0, -0.15];
const HI: [f32; 3] = [0.2, 0.3, 0.15];

/// y-up file coordinates → internal z-up: (x, y, z) → (x, -z, y).
fn zup(p: [f32; 3]) -> [f32; 3] {
    [p[0], -p[2], p[1]]
}

/// Triangles as corner coordinates, rotated so the smallest corner comes
/// first (winding kept), sorted: comparable across vertex orderings.
fn canonical_triangles(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[[i64; 3]; 3]> {
    let q = |p: [f32; 3]| p.map(|c| (c as f64 * 1e5).round() as i64);
    let mut out: Vec<[[i64; 3]; 3]> = faces
        .iter()
        .map(|f| {
            let t = f.map(|i| q(vertices[i as usize]));
            let k = (0..3).min_by_key(|&k| t[k]).unwrap();
            [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
        })
        .collect();
    out.sort();
    out
}

fn mesh_triangles(mesh: &ObjectMesh) -> Vec<[[i64; 3]; 3]> {
    let v: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| v.to_array()).collect();
    canonical_triangles(&v, &mesh.faces)
}

/// Triangles of the box after `map` (file → internal coordinates).
fn expected_triangles(map: impl Fn([f32; 3]) -> [f32; 3]) -> Vec<[[i64; 3]; 3]> {
    let (v, f) = box_mesh(LO, HI);
    let v: Vec<[f32; 3]> = v.into_iter().map(map).collect();
    canonical_triangles(&v, &f)
}

/// Signed volume of a closed mesh: positive when triangles wind outward.
fn signed_volume(mesh: &ObjectMesh) -> f64 {
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize].as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

fn box_volume() -> f64 {
    (0..3).map(|k| f64::from(HI[k] - LO[k])).product()
}

#[test]
fn every_format_loads_the_box_in_z_up_metres() {
    let (v, f) = box_mesh(LO, HI);
    let files: Vec<(&str, Vec<u8>, MeshFormat)> = vec![
        ("box.obj", obj(&v, &f, false).into_bytes(), MeshFormat::Obj),
        ("quads.OBJ", obj(&v, &f, true).into_bytes(), MeshFormat::Obj),
        ("box.ply", ply_ascii(&v, &f).into_bytes(), MeshFormat::Ply),
        ("le.ply", ply_binary(&v, &f, false, false), MeshFormat::Ply),
        (
            "be_double.ply",
            ply_binary(&v, &f, true, true),
            MeshFormat::Ply,
        ),
        (
            "box.glb",
            glb(&v, &f, NodeTransform::None, [0.0; 3]),
            MeshFormat::Glb,
        ),
        (
            "box.gltf",
            gltf_embedded(&v, &f, NodeTransform::None, [0.0; 3]).into_bytes(),
            MeshFormat::Gltf,
        ),
        // No extension: the magic bytes decide.
        ("upload", ply_binary(&v, &f, false, false), MeshFormat::Ply),
    ];
    let expected = expected_triangles(zup);
    for (name, bytes, format) in files {
        let (mesh, report) = load_mesh(name, &bytes, &MeshOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(report.format, format, "{name}");
        assert_eq!(mesh.faces.len(), 12, "{name}");
        assert_eq!(mesh_triangles(&mesh), expected, "{name}");
        assert!((signed_volume(&mesh) - box_volume()).abs() < 1e-6, "{name}");
        assert_eq!(report.unit, MeshUnit::Metre);
        assert_eq!(report.unit_source, UnitSource::Assumed);
        assert_eq!(report.vertex_count, mesh.vertices.len());
        // Box y in [0, 0.3] becomes internal z in [0, 0.3]; file z becomes -y.
        assert_eq!(report.bounds_min, Vec3::new(-0.2, -0.15, 0.0), "{name}");
        assert_eq!(report.bounds_max, Vec3::new(0.2, 0.15, 0.3), "{name}");
        assert!((report.centroid - Vec3::new(0.0, 0.0, 0.15)).length() < 1e-6);
        assert_eq!(report.lowest_point.z, 0.0);
        assert_eq!(report.degenerate_faces, 0);
    }
}

#[test]
fn z_up_option_keeps_file_axes() {
    let (v, f) = box_mesh(LO, HI);
    let opts = MeshOptions {
        up_axis: Some(UpAxis::Z),
        ..MeshOptions::default()
    };
    let (mesh, report) = load_mesh("box.obj", obj(&v, &f, false).as_bytes(), &opts).unwrap();
    assert_eq!(mesh_triangles(&mesh), expected_triangles(|p| p));
    assert_eq!(report.bounds_min, Vec3::from_array(LO));
    assert_eq!(report.up_axis, UpAxis::Z);
}

#[test]
fn obj_objects_are_merged() {
    let (v, f) = box_mesh(LO, HI);
    let mut text = obj(&v, &f[..6], false);
    text.push_str("o second\n");
    for face in &f[6..] {
        text.push_str(&format!(
            "f {} {} {}\n",
            face[0] + 1,
            face[1] + 1,
            face[2] + 1
        ));
    }
    let (mesh, report) = load_mesh("two.obj", text.as_bytes(), &MeshOptions::default()).unwrap();
    assert_eq!(mesh_triangles(&mesh), expected_triangles(zup));
    assert!(report.warnings.iter().any(|w| w.contains("merged 2")));
}

fn transformed(m: DMat4) -> impl Fn([f32; 3]) -> [f32; 3] {
    move |p| {
        let q = m.transform_point3(DVec3::new(p[0].into(), p[1].into(), p[2].into()));
        zup(q.as_vec3().to_array())
    }
}

#[test]
fn gltf_node_transforms_are_flattened() {
    let (v, f) = box_mesh(LO, HI);
    let t = [0.5, -1.0, 2.0];
    let r = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    let s = [1.0, 2.0, 0.5];
    let child_t = [0.1, 0.0, 0.0];
    let parent = DMat4::from_scale_rotation_translation(s.into(), r, t.into());
    let world = parent * DMat4::from_translation(child_t.into());
    let expected = expected_triangles(transformed(world));
    for (name, bytes) in [
        (
            "trs.glb",
            glb(&v, &f, NodeTransform::Trs(t, r.to_array(), s), child_t),
        ),
        (
            "matrix.glb",
            glb(
                &v,
                &f,
                NodeTransform::Matrix(parent.to_cols_array()),
                child_t,
            ),
        ),
        (
            "trs.gltf",
            gltf_embedded(&v, &f, NodeTransform::Trs(t, r.to_array(), s), child_t).into_bytes(),
        ),
    ] {
        let (mesh, report) = load_mesh(name, &bytes, &MeshOptions::default()).unwrap();
        assert_eq!(mesh_triangles(&mesh), expected, "{name}");
        // The line primitive in the fixture is skipped, and said so.
        assert!(
            report
                .warnings
                .iter()
                .any(|w| w.contains("points or lines"))
        );
    }
}

#[test]
fn mirroring_gltf_transform_keeps_triangles_outward() {
    let (v, f) = box_mesh(LO, HI);
    let mirror = NodeTransform::Trs([0.0; 3], [0.0, 0.0, 0.0, 1.0], [-1.0, 1.0, 1.0]);
    let (mesh, _) = load_mesh(
        "m.glb",
        &glb(&v, &f, mirror, [0.0; 3]),
        &MeshOptions::default(),
    )
    .unwrap();
    assert!((signed_volume(&mesh) - box_volume()).abs() < 1e-6);
}

#[test]
fn gltf_without_indices_and_with_strips() {
    let (v, f) = box_mesh(LO, HI);
    // Non-indexed: one vertex per triangle corner.
    let soup: Vec<[f32; 3]> = f.iter().flat_map(|t| t.map(|i| v[i as usize])).collect();
    let (mut json, bin) = glb_json(&soup, &[]);
    json["meshes"][0]["primitives"][0]
        .as_object_mut()
        .unwrap()
        .remove("indices");
    let (mesh, _) = load_mesh(
        "soup.glb",
        &glb_container(&json, &bin),
        &MeshOptions::default(),
    )
    .unwrap();
    assert_eq!(mesh_triangles(&mesh), expected_triangles(zup));

    // A strip of 4 vertices is two triangles sharing an edge, same winding.
    let quad = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let (mut json, bin) = glb_json(&quad, &[]);
    json["meshes"][0]["primitives"][0]["mode"] = 5.into();
    json["meshes"][0]["primitives"][0]
        .as_object_mut()
        .unwrap()
        .remove("indices");
    let opts = MeshOptions {
        up_axis: Some(UpAxis::Z),
        ..MeshOptions::default()
    };
    let (mesh, _) = load_mesh("strip.glb", &glb_container(&json, &bin), &opts).unwrap();
    assert_eq!(mesh.faces, vec![[0, 1, 2], [2, 1, 3]]);
    for t in &mesh.faces {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        assert!((b - a).cross(c - a).z > 0.0, "strip triangle {t:?} flipped");
    }
}

#[test]
fn centimetre_and_millimetre_meshes_are_detected_and_rescaled() {
    let cases = [
        (100.0, MeshUnit::Centimetre),
        (1000.0, MeshUnit::Millimetre),
    ];
    for (scale, unit) in cases {
        let lo = LO.map(|c| c * scale);
        let hi = HI.map(|c| c * scale);
        let (v, f) = box_mesh(lo, hi);
        let (mesh, report) = load_mesh(
            "big.obj",
            obj(&v, &f, false).as_bytes(),
            &MeshOptions::default(),
        )
        .unwrap();
        assert_eq!(report.unit, unit);
        assert_eq!(report.unit_source, UnitSource::Detected);
        assert!(report.warnings.iter().any(|w| w.contains(unit.symbol())));
        let extent = report.extent_m();
        assert!(
            (extent - Vec3::new(0.4, 0.3, 0.3)).length() < 1e-5,
            "{extent}"
        );
        assert!((mesh.vertices.iter().map(|v| v.z).fold(f32::MIN, f32::max) - 0.3).abs() < 1e-5);
    }
}

#[test]
fn given_unit_wins_and_implausible_sizes_warn() {
    let (v, f) = box_mesh(LO.map(|c| c * 100.0), HI.map(|c| c * 100.0));
    let text = obj(&v, &f, false);
    let opts = MeshOptions {
        unit: Some(MeshUnit::Metre),
        ..MeshOptions::default()
    };
    let (_, report) = load_mesh("big.obj", text.as_bytes(), &opts).unwrap();
    assert_eq!(report.unit_source, UnitSource::Given);
    assert!(report.warnings.iter().any(|w| w.contains("plausible")));

    // 1 cm across in metres: nothing fits better, so metres with a warning.
    let (v, f) = box_mesh([0.0; 3], [0.01; 3]);
    let (_, report) = load_mesh(
        "tiny.obj",
        obj(&v, &f, false).as_bytes(),
        &MeshOptions::default(),
    )
    .unwrap();
    assert_eq!(report.unit, MeshUnit::Metre);
    assert_eq!(report.unit_source, UnitSource::Assumed);
    assert!(report.warnings.iter().any(|w| w.contains("plausible")));

    // 5 km across: too big even in mm.
    let (v, f) = box_mesh([0.0; 3], [5000.0; 3]);
    let (_, report) = load_mesh(
        "huge.obj",
        obj(&v, &f, false).as_bytes(),
        &MeshOptions::default(),
    )
    .unwrap();
    assert_eq!(report.unit_source, UnitSource::Assumed);
    assert!(report.warnings.iter().any(|w| w.contains("plausible")));
}

#[test]
fn degenerate_triangles_are_counted() {
    let text = "v 0 0 0\nv 0.5 0 0\nv 0 0.5 0\nf 1 2 3\nf 1 1 2\n";
    let (mesh, report) = load_mesh("d.obj", text.as_bytes(), &MeshOptions::default()).unwrap();
    assert_eq!(mesh.faces.len(), 2);
    assert_eq!(report.degenerate_faces, 1);
    assert!(report.warnings.iter().any(|w| w.contains("zero area")));
}

#[test]
fn ply_polygons_are_fan_triangulated() {
    let text = "ply\nformat ascii 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n0 0 0\n1 0 0\n1 1 0\n0.5 1.5 0\n0 1 0\n5 0 1 2 3 4\n";
    let opts = MeshOptions {
        up_axis: Some(UpAxis::Z),
        ..MeshOptions::default()
    };
    let (mesh, _) = load_mesh("pentagon.ply", text.as_bytes(), &opts).unwrap();
    assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
}

#[test]
fn obj_attribute_indices_are_ignored_even_when_absurd() {
    // Texture and normal indices tobj would overflow on (it panicked on these
    // before the geometry-only pass), colours after positions, and a weight.
    let text = "v 0 0 0 1 0 0\nv 2 0 0 2\nv 0 1 0\nvt 0.5\nvn 0 0 1\n\
                f 1/9223372036854775807 2//-9223372036854775807 3/1/1\n";
    let opts = MeshOptions {
        up_axis: Some(UpAxis::Z),
        ..MeshOptions::default()
    };
    let (mesh, _) = load_mesh("attrs.obj", text.as_bytes(), &opts).unwrap();
    assert_eq!(mesh.faces.len(), 1);
    // `v 2 0 0 2` is (1, 0, 0) after dividing by w.
    assert!(mesh.vertices.contains(&Vec3::new(1.0, 0.0, 0.0)));
}

#[test]
fn required_material_extensions_are_ignored_but_geometry_ones_are_not() {
    let (v, f) = box_mesh(LO, HI);
    let (mut json, bin) = glb_json(&v, &f);
    json["extensionsRequired"] =
        serde_json::json!(["KHR_texture_transform", "KHR_materials_unlit"]);
    let (mesh, report) = load_mesh(
        "tex.glb",
        &glb_container(&json, &bin),
        &MeshOptions::default(),
    )
    .unwrap();
    assert_eq!(mesh.faces.len(), 12);
    assert_eq!(
        report
            .warnings
            .iter()
            .filter(|w| w.contains("ignored required gltf extension"))
            .count(),
        2
    );
    for geometry in [
        "EXT_meshopt_compression",
        "EXT_mesh_gpu_instancing",
        "KHR_mesh_quantization",
    ] {
        json["extensionsRequired"] = serde_json::json!([geometry]);
        let err = load_mesh(
            "g.glb",
            &glb_container(&json, &bin),
            &MeshOptions::default(),
        )
        .unwrap_err();
        assert!(err.to_string().contains(geometry), "{err}");
    }
}
