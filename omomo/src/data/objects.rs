//! Parametric household objects: the shape families of the OMOMO capture
//! set (boxes, chairs, tables, stools, a mop, a floor lamp, a suitcase, a
//! trash can, a monitor), each with randomised dimensions, a closed
//! [`ObjectMesh`] and the grasp points a person would use; plus one
//! training-only family of random primitive stacks ([`ObjectKind::Assembly`],
//! [`ObjectKind::AUGMENT`]) that is no household object at all.
//!
//! Object frame: metres, z up, origin at the centre of the footprint on the
//! floor (the object rests on z = 0). A person interacting with the object
//! stands on its **−y side facing +y**; their left hand works on the −x side.

use capture_format::ObjectMesh;
use glam::Vec3;

use super::mesh_build::MeshBuilder;
use super::pcg::Pcg32;

/// Shape family of a generated object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ObjectKind {
    /// A small carton, 25–40 cm.
    SmallBox,
    /// A large carton, 45–70 cm.
    LargeBox,
    /// A four-legged chair with a backrest on its −y side.
    Chair,
    /// A four-legged table.
    Table,
    /// A round three-legged stool.
    Stool,
    /// A mop: a long pole with a flat head.
    Mop,
    /// A floor lamp: base disc, pole, shade.
    Lamp,
    /// A wheeled suitcase with an extended telescopic handle.
    Suitcase,
    /// A cylindrical trash can.
    TrashCan,
    /// A desktop monitor on a stand.
    Monitor,
    /// Training-only shape augmentation: a random stack of primitives (a box
    /// or a tapered cylinder, on legs or not, with or without a pole and a
    /// cap on top) whose outline says nothing about which side the person
    /// works from. Families seen in training carry that cue in their shape
    /// (a chair's backrest, a monitor's screen); this one makes stage 1 read
    /// it from the object's motion instead, as it must for families it has
    /// never seen.
    Assembly,
}

impl ObjectKind {
    /// Every kind, in a fixed order.
    pub const ALL: [ObjectKind; 10] = [
        ObjectKind::SmallBox,
        ObjectKind::LargeBox,
        ObjectKind::Chair,
        ObjectKind::Table,
        ObjectKind::Stool,
        ObjectKind::Mop,
        ObjectKind::Lamp,
        ObjectKind::Suitcase,
        ObjectKind::TrashCan,
        ObjectKind::Monitor,
    ];

    /// Families generated only to augment training data (never in
    /// [`Self::ALL`], so adding them leaves every dataset of `ALL` as it was,
    /// and never evaluated: [`super::SplitConfig`] puts them in training).
    pub const AUGMENT: [ObjectKind; 1] = [ObjectKind::Assembly];

    /// Stable lowercase name (used in dataset files and split lists).
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::SmallBox => "smallbox",
            ObjectKind::LargeBox => "largebox",
            ObjectKind::Chair => "chair",
            ObjectKind::Table => "table",
            ObjectKind::Stool => "stool",
            ObjectKind::Mop => "mop",
            ObjectKind::Lamp => "lamp",
            ObjectKind::Suitcase => "suitcase",
            ObjectKind::TrashCan => "trashcan",
            ObjectKind::Monitor => "monitor",
            ObjectKind::Assembly => "assembly",
        }
    }

    /// The kind with this [`Self::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .chain(Self::AUGMENT)
            .find(|k| k.name() == name)
    }
}

/// A grasp: where a palm joint goes, in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Point on the surface, object frame, metres.
    pub point: Vec3,
    /// Outward surface normal at the point (unit).
    pub normal: Vec3,
}

impl Grasp {
    fn new(point: Vec3, normal: Vec3) -> Self {
        Self {
            point,
            normal: normal.normalize(),
        }
    }

    /// Where the palm joint (the middle-finger knuckle) sits when the hand
    /// rests on this grasp: 2 cm out along the normal.
    pub fn palm_target(&self) -> Vec3 {
        self.point + self.normal * 0.02
    }
}

/// A generated object: shape family, dimensions, mesh and grasps.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectModel {
    /// Shape family.
    pub kind: ObjectKind,
    /// Closed mesh in the object frame (see the module doc).
    pub mesh: ObjectMesh,
    /// Axis-aligned half extents in x and y of the footprint, and the height.
    pub half_x: f32,
    /// Half extent in y (depth), metres.
    pub half_y: f32,
    /// Height, metres.
    pub height: f32,
    /// Two-handed grasp for lifting (left, right), when the object can be
    /// lifted.
    pub lift: Option<[Grasp; 2]>,
    /// Two-handed grasp on the −y face for pushing and pulling.
    pub push: Option<[Grasp; 2]>,
    /// One-handed grasp for dragging (used by the right hand).
    pub handle: Option<Grasp>,
    /// Two-handed grasp for tilting and turning in place.
    pub tilt: Option<[Grasp; 2]>,
    /// Whether the object is small and light enough to lift overhead.
    pub overhead: bool,
    /// Lean angle (radians, about the object's x axis, top towards −y) used
    /// when dragging, e.g. a suitcase rolled on its wheels.
    pub drag_tilt: f32,
}

/// Vertex spacing of generated meshes, metres.
const SPACING: f32 = 0.04;

fn side_pair(half_x: f32, z: f32) -> [Grasp; 2] {
    [
        Grasp::new(Vec3::new(-half_x, 0.0, z), -Vec3::X),
        Grasp::new(Vec3::new(half_x, 0.0, z), Vec3::X),
    ]
}

fn front_pair(x: f32, y_face: f32, z: f32) -> [Grasp; 2] {
    [
        Grasp::new(Vec3::new(-x, y_face, z), -Vec3::Y),
        Grasp::new(Vec3::new(x, y_face, z), -Vec3::Y),
    ]
}

fn legs(b: &mut MeshBuilder, hx: f32, hy: f32, leg: f32, top: f32) {
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            let c = Vec3::new(sx * (hx - leg), sy * (hy - leg), 0.0);
            b.cuboid(
                c - Vec3::new(leg / 2.0, leg / 2.0, 0.0),
                c + Vec3::new(leg / 2.0, leg / 2.0, top),
                SPACING,
            );
        }
    }
}

/// Draws one object of `kind` with random dimensions.
pub fn generate_object(kind: ObjectKind, rng: &mut Pcg32) -> ObjectModel {
    let mut b = MeshBuilder::new();
    let mut model = ObjectModel {
        kind,
        mesh: ObjectMesh {
            vertices: Vec::new(),
            faces: Vec::new(),
        },
        half_x: 0.0,
        half_y: 0.0,
        height: 0.0,
        lift: None,
        push: None,
        handle: None,
        tilt: None,
        overhead: false,
        drag_tilt: 0.0,
    };
    match kind {
        ObjectKind::SmallBox | ObjectKind::LargeBox => {
            let (lo, hi) = if kind == ObjectKind::SmallBox {
                (0.25, 0.40)
            } else {
                (0.45, 0.70)
            };
            let (w, d, h) = (rng.range(lo, hi), rng.range(lo, hi), rng.range(lo, hi));
            b.cuboid(
                Vec3::new(-w / 2.0, -d / 2.0, 0.0),
                Vec3::new(w / 2.0, d / 2.0, h),
                SPACING,
            );
            model.half_x = w / 2.0;
            model.half_y = d / 2.0;
            model.height = h;
            model.lift = Some(side_pair(w / 2.0, h * rng.range(0.55, 0.75)));
            model.push = Some(front_pair(w * 0.3, -d / 2.0, h * 0.75));
            model.tilt = Some(side_pair(w / 2.0, h * 0.85));
            model.overhead = kind == ObjectKind::SmallBox;
        }
        ObjectKind::Chair => {
            let (w, d) = (rng.range(0.42, 0.52), rng.range(0.42, 0.52));
            let seat_h = rng.range(0.42, 0.48);
            let back_h = rng.range(0.82, 0.95);
            let (leg, seat_t, back_t) = (0.035, 0.05, 0.04);
            legs(&mut b, w / 2.0, d / 2.0, leg, seat_h - seat_t);
            b.cuboid(
                Vec3::new(-w / 2.0, -d / 2.0, seat_h - seat_t),
                Vec3::new(w / 2.0, d / 2.0, seat_h),
                SPACING,
            );
            b.cuboid(
                Vec3::new(-w / 2.0, -d / 2.0, seat_h),
                Vec3::new(w / 2.0, -d / 2.0 + back_t, back_h),
                SPACING,
            );
            model.half_x = w / 2.0;
            model.half_y = d / 2.0;
            model.height = back_h;
            model.lift = Some(side_pair(w / 2.0, seat_h - seat_t / 2.0));
            model.push = Some(front_pair(w * 0.3, -d / 2.0, back_h - 0.04));
            model.handle = Some(Grasp::new(
                Vec3::new(w * 0.3, -d / 2.0 + back_t / 2.0, back_h),
                Vec3::Z,
            ));
            model.tilt = Some([
                Grasp::new(
                    Vec3::new(-w / 2.0, -d / 2.0 + back_t / 2.0, back_h - 0.05),
                    -Vec3::X,
                ),
                Grasp::new(
                    Vec3::new(w / 2.0, -d / 2.0 + back_t / 2.0, back_h - 0.05),
                    Vec3::X,
                ),
            ]);
        }
        ObjectKind::Table => {
            let (w, d) = (rng.range(0.8, 1.2), rng.range(0.5, 0.7));
            let h = rng.range(0.70, 0.76);
            let top_t = 0.04;
            legs(&mut b, w / 2.0, d / 2.0, 0.05, h - top_t);
            b.cuboid(
                Vec3::new(-w / 2.0, -d / 2.0, h - top_t),
                Vec3::new(w / 2.0, d / 2.0, h),
                SPACING,
            );
            model.half_x = w / 2.0;
            model.half_y = d / 2.0;
            model.height = h;
            let grasp_x = rng.range(0.22, 0.32);
            let edge = front_pair(grasp_x, -d / 2.0, h - top_t / 2.0);
            model.lift = Some(edge);
            model.push = Some(edge);
            model.tilt = Some(edge);
        }
        ObjectKind::Stool => {
            let r = rng.range(0.15, 0.20);
            let h = rng.range(0.45, 0.65);
            let seat_t = 0.04;
            for k in 0..3 {
                let a = std::f32::consts::TAU * k as f32 / 3.0 + 0.5;
                let c = Vec3::new(a.cos(), a.sin(), 0.0) * (r * 0.7);
                b.cylinder(c, 0.018, h - seat_t, SPACING);
            }
            b.cylinder(Vec3::new(0.0, 0.0, h - seat_t), r, seat_t, SPACING);
            model.half_x = r;
            model.half_y = r;
            model.height = h;
            model.lift = Some(side_pair(r, h - seat_t / 2.0));
            model.tilt = Some(side_pair(r, h - seat_t / 2.0));
            model.overhead = true;
        }
        ObjectKind::Mop | ObjectKind::Lamp => {
            let pole_r = if kind == ObjectKind::Mop {
                0.014
            } else {
                0.016
            };
            let h = if kind == ObjectKind::Mop {
                rng.range(1.2, 1.4)
            } else {
                rng.range(1.45, 1.7)
            };
            if kind == ObjectKind::Mop {
                let (hw, hd) = (rng.range(0.13, 0.2), 0.05);
                b.cuboid(Vec3::new(-hw, -hd, 0.0), Vec3::new(hw, hd, 0.05), SPACING);
                b.cylinder(Vec3::new(0.0, 0.0, 0.05), pole_r, h - 0.05, SPACING);
                model.half_x = hw;
                model.half_y = hd;
            } else {
                let base_r = rng.range(0.13, 0.18);
                let shade_r = rng.range(0.16, 0.22);
                b.cylinder(Vec3::ZERO, base_r, 0.03, SPACING);
                b.cylinder(Vec3::new(0.0, 0.0, 0.03), pole_r, h - 0.28, SPACING);
                b.frustum(
                    Vec3::new(0.0, 0.0, h - 0.28),
                    shade_r,
                    shade_r * 0.6,
                    0.28,
                    SPACING,
                );
                model.half_x = shade_r;
                model.half_y = shade_r;
            }
            model.height = h;
            let (z_low, z_high) = (rng.range(0.75, 0.9), rng.range(1.0, 1.15));
            let pole = |z: f32, side: f32| {
                Grasp::new(
                    Vec3::new(side * pole_r * 0.5, -pole_r, z),
                    Vec3::new(side * 0.5, -1.0, 0.0),
                )
            };
            model.lift = Some([pole(z_high, -1.0), pole(z_low, 1.0)]);
            model.tilt = Some([pole(z_high, -1.0), pole(z_low, 1.0)]);
            model.handle = Some(pole(z_low + 0.1, 1.0));
        }
        ObjectKind::Suitcase => {
            let (w, d, h) = (
                rng.range(0.36, 0.46),
                rng.range(0.20, 0.28),
                rng.range(0.52, 0.68),
            );
            let handle_h = rng.range(0.95, 1.05);
            b.cuboid(
                Vec3::new(-w / 2.0, -d / 2.0, 0.04),
                Vec3::new(w / 2.0, d / 2.0, h),
                SPACING,
            );
            for sx in [-1.0, 1.0] {
                b.cylinder(Vec3::new(sx * w * 0.35, -d * 0.3, 0.0), 0.03, 0.05, SPACING);
                b.cylinder(
                    Vec3::new(sx * w * 0.3, -d * 0.3, h),
                    0.01,
                    handle_h - h,
                    SPACING,
                );
            }
            b.cuboid(
                Vec3::new(-w * 0.32, -d * 0.3 - 0.015, handle_h - 0.03),
                Vec3::new(w * 0.32, -d * 0.3 + 0.015, handle_h),
                SPACING,
            );
            model.half_x = w / 2.0;
            model.half_y = d / 2.0;
            model.height = handle_h;
            model.lift = Some(side_pair(w / 2.0, h * 0.7));
            model.handle = Some(Grasp::new(Vec3::new(0.0, -d * 0.3, handle_h), Vec3::Z));
            model.drag_tilt = rng.range(0.35, 0.5);
        }
        ObjectKind::TrashCan => {
            let r = rng.range(0.14, 0.22);
            let h = rng.range(0.40, 0.70);
            b.frustum(Vec3::ZERO, r * 0.85, r, h, SPACING);
            model.half_x = r;
            model.half_y = r;
            model.height = h;
            model.lift = Some(side_pair(r * 0.97, h * 0.85));
            model.push = Some(front_pair(r * 0.45, -r * 0.9, h * 0.8));
            model.tilt = Some(side_pair(r * 0.97, h * 0.85));
            model.overhead = r < 0.18 && h < 0.5;
        }
        ObjectKind::Monitor => {
            let (w, sh) = (rng.range(0.48, 0.62), rng.range(0.30, 0.38));
            let lift = rng.range(0.10, 0.16);
            b.cuboid(
                Vec3::new(-0.11, -0.09, 0.0),
                Vec3::new(0.11, 0.09, 0.02),
                SPACING,
            );
            b.cuboid(
                Vec3::new(-0.025, 0.0, 0.02),
                Vec3::new(0.025, 0.03, lift + 0.05),
                SPACING,
            );
            b.cuboid(
                Vec3::new(-w / 2.0, -0.03, lift),
                Vec3::new(w / 2.0, 0.0, lift + sh),
                SPACING,
            );
            model.half_x = w / 2.0;
            model.half_y = 0.09;
            model.height = lift + sh;
            let z = lift + sh * 0.5;
            model.lift = Some([
                Grasp::new(Vec3::new(-w / 2.0, -0.015, z), -Vec3::X),
                Grasp::new(Vec3::new(w / 2.0, -0.015, z), Vec3::X),
            ]);
        }
        ObjectKind::Assembly => assembly(&mut b, &mut model, rng),
    }
    model.mesh = b.build();
    model
}

/// [`ObjectKind::Assembly`]: fills `b` and the dimensions and grasps of
/// `model`. Every grasp kind is present, so every verb applies; the push
/// face is at least 0.3 m high.
fn assembly(b: &mut MeshBuilder, model: &mut ObjectModel, rng: &mut Pcg32) {
    let round = rng.range(0.0, 1.0) < 0.5;
    // Half extents at the body's top (a round body may taper downwards).
    let (hx, hy) = if round {
        let r = rng.range(0.12, 0.35);
        (r, r)
    } else {
        (rng.range(0.1, 0.4), rng.range(0.08, 0.35))
    };
    let base = if rng.range(0.0, 1.0) < 0.35 {
        rng.range(0.15, 0.45)
    } else {
        0.0
    };
    let body_h = rng.range((0.42 - base).max(0.12), 0.95 - 0.5 * base);
    let top = base + body_h;
    let taper = if round { rng.range(0.75, 1.0) } else { 1.0 };
    if base > 0.0 {
        if round {
            for k in 0..3 {
                let a = std::f32::consts::TAU * k as f32 / 3.0;
                let c = Vec3::new(a.cos(), a.sin(), 0.0) * (hx * taper * 0.7);
                b.cylinder(c, 0.018, base, SPACING);
            }
        } else {
            legs(b, hx, hy, 0.03, base);
        }
    }
    if round {
        b.frustum(Vec3::new(0.0, 0.0, base), hx * taper, hx, body_h, SPACING);
    } else {
        b.cuboid(Vec3::new(-hx, -hy, base), Vec3::new(hx, hy, top), SPACING);
    }
    // The body's half width at height z (its radius, when round).
    let half_at = |z: f32| hx * (taper + (1.0 - taper) * (z - base) / body_h);
    let mut height = top;
    let pole = (rng.range(0.0, 1.0) < 0.35).then(|| {
        let (length, radius) = (rng.range(0.2, 0.7), rng.range(0.015, 0.03));
        b.cylinder(Vec3::new(0.0, 0.0, top), radius, length, SPACING);
        height += length;
        if rng.range(0.0, 1.0) < 0.5 {
            let (cap_r, cap_h) = (rng.range(0.06, hx.min(0.2)), rng.range(0.03, 0.1));
            b.cylinder(Vec3::new(0.0, 0.0, height), cap_r, cap_h, SPACING);
            height += cap_h;
        }
        (length, radius)
    });
    model.half_x = hx;
    model.half_y = hy;
    model.height = height;
    let z_lift = base + body_h * rng.range(0.5, 0.9);
    model.lift = Some(side_pair(half_at(z_lift), z_lift));
    let z_tilt = base + body_h * 0.9;
    model.tilt = Some(side_pair(half_at(z_tilt), z_tilt));
    let z_push = base + body_h * 0.8;
    model.push = Some(if round {
        front_pair(half_at(z_push) * 0.45, -half_at(z_push) * 0.89, z_push)
    } else {
        front_pair(hx * 0.6, -hy, z_push)
    });
    model.handle = Some(match pole {
        Some((length, radius)) => Grasp::new(Vec3::new(0.0, -radius, top + 0.8 * length), -Vec3::Y),
        // On the top, halfway from the centre to the person's side.
        None => Grasp::new(Vec3::new(0.0, -0.5 * hy, top), Vec3::Z),
    });
    model.overhead = hx < 0.25 && hy < 0.25 && height < 0.7;
    model.drag_tilt = if pole.is_some() {
        rng.range(0.2, 0.45)
    } else {
        rng.range(0.0, 0.3)
    };
}

#[cfg(test)]
mod tests {
    use super::super::mesh_build::signed_volume;
    use super::*;

    #[test]
    fn every_kind_rests_on_the_floor_with_grasps_on_its_surface() {
        let mut rng = Pcg32::new(11, 0);
        for kind in ObjectKind::ALL.into_iter().chain(ObjectKind::AUGMENT) {
            let draws = if kind == ObjectKind::Assembly { 60 } else { 3 };
            for _ in 0..draws {
                let obj = generate_object(kind, &mut rng);
                let (lo, hi) = obj.mesh.bounds().expect("non-empty mesh");
                assert!(lo.z.abs() < 1e-6, "{kind:?} floor {}", lo.z);
                assert!((hi.z - obj.height).abs() < 1e-4, "{kind:?} height");
                assert!(signed_volume(&obj.mesh) > 0.0, "{kind:?} orientation");
                assert!(
                    obj.mesh
                        .faces
                        .iter()
                        .flatten()
                        .all(|&i| (i as usize) < obj.mesh.vertices.len())
                );
                let grasps = obj
                    .lift
                    .iter()
                    .chain(&obj.push)
                    .chain(&obj.tilt)
                    .flatten()
                    .chain(&obj.handle);
                for g in grasps {
                    let nearest = obj
                        .mesh
                        .vertices
                        .iter()
                        .map(|v| v.distance(g.point))
                        .fold(f32::INFINITY, f32::min);
                    // Within the 5 cm contact threshold of the reference.
                    assert!(
                        nearest < 0.035,
                        "{kind:?} grasp {:?} is {nearest} m from the mesh",
                        g.point
                    );
                }
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for kind in ObjectKind::ALL.into_iter().chain(ObjectKind::AUGMENT) {
            assert_eq!(ObjectKind::from_name(kind.name()), Some(kind));
        }
        assert_eq!(ObjectKind::from_name("piano"), None);
    }
}
