//! Contact constraints on a synthetic grab – carry – release – walk away –
//! re-grab clip with known contact frames.

use glam::{Quat, Vec3};
use motion_format::synthetic::box_mesh;
use omomo::contact::{
    ContactError, ContactMode, ContactSolver, HysteresisConfig, REFERENCE_CONTACT_DISTANCE,
};

const FRAMES: usize = 240;
/// Ground-truth contact spans of the right palm, `[start, end)`.
const GT_SPANS: [(usize, usize); 2] = [(45, 125), (190, 240)];
/// Where the right palm holds the box, object frame: 1 cm off the +x face.
const GRIP: Vec3 = Vec3::new(0.21, 0.0, 0.05);

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Piecewise smooth interpolation through `(frame, value)` keys.
fn keyed<T: Copy>(keys: &[(usize, T)], t: usize, lerp: impl Fn(T, T, f32) -> T) -> T {
    for pair in keys.windows(2) {
        let ((a, va), (b, vb)) = (pair[0], pair[1]);
        if t <= b {
            return lerp(
                va,
                vb,
                smoothstep((t.saturating_sub(a)) as f32 / (b - a) as f32),
            );
        }
    }
    keys[keys.len() - 1].1
}

/// The box (8 s at 30 fps): at rest, carried (lifted, turned), set down,
/// left alone, re-grabbed and carried again. Speeds stay below 1 m/s.
fn object_pose(t: usize) -> (Quat, Vec3) {
    let a = Vec3::new(1.0, 0.0, 0.15);
    let b = Vec3::new(1.8, 0.5, 0.15);
    let c = Vec3::new(2.3, 1.0, 0.15);
    let keys = [
        (0, (a, 0.0)),
        (60, (a, 0.0)),
        (110, (b, 0.8)),
        (200, (b, 0.8)),
        (235, (c, 0.3)),
        (239, (c, 0.3)),
    ];
    let (mut p, yaw) = keyed(&keys, t, |(p0, y0), (p1, y1), w| {
        (p0.lerp(p1, w), y0 + (y1 - y0) * w)
    });
    // Lifted by up to 20 cm while carried.
    if (60..110).contains(&t) {
        p.z += 0.2 * (std::f32::consts::PI * (t - 60) as f32 / 50.0).sin();
    }
    (Quat::from_rotation_z(yaw), p)
}

/// An object-frame point carried by the box at frame `t`.
fn on_box(t: usize, local: Vec3) -> Vec3 {
    let (q, p) = object_pose(t);
    q * local + p
}

/// Ground-truth right palm: attached during the spans; otherwise reaching,
/// leaving straight off the gripped face, waiting half a metre away.
fn gt_right(t: usize) -> Vec3 {
    if GT_SPANS.iter().any(|(s, e)| (*s..*e).contains(&t)) {
        return on_box(t, GRIP);
    }
    let start = on_box(0, GRIP + Vec3::new(0.4, -0.2, 0.3));
    let away = on_box(125, GRIP + Vec3::new(0.5, 0.0, 0.2));
    let free = [
        (0, start),
        (20, start),
        (45, on_box(45, GRIP)),
        (125, on_box(124, GRIP)),
        (150, away),
        (165, away),
        (190, on_box(190, GRIP)),
    ];
    keyed(&free, t, |a, b, w| a.lerp(b, w))
}

/// What stage 1 might predict: the truth plus a slow drift and a jitter, and
/// one smooth wobble of 3.5 cm off the box during the first carry.
fn predicted_right(t: usize) -> Vec3 {
    let tf = t as f32;
    let drift = Vec3::new(
        (0.11 * tf).sin(),
        (0.07 * tf + 1.0).cos(),
        (0.05 * tf).sin(),
    ) * 0.012;
    let jitter = Vec3::new((2.3 * tf).sin(), (3.1 * tf).cos(), (1.7 * tf + 0.5).sin()) * 0.002;
    let (q, _) = object_pose(t);
    let bump = if (80..92).contains(&t) {
        (std::f32::consts::PI * (tf - 80.0) / 12.0).sin()
    } else {
        0.0
    };
    let wobble = q * Vec3::X * (0.035 * bump);
    gt_right(t) + drift + jitter + wobble
}

/// The left palm stays well away from the box the whole time: beyond the
/// 0.6 m within which a palm near a *moving* object is taken to hold it.
fn predicted_left(t: usize) -> Vec3 {
    gt_right(t) + Vec3::new(-0.2, 1.0, 0.1)
}

struct Clip {
    solver: ContactSolver,
    poses: Vec<(Quat, Vec3)>,
    left: Vec<Vec3>,
    right: Vec<Vec3>,
    gt: Vec<bool>,
}

fn clip() -> Clip {
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    Clip {
        solver: ContactSolver::new(&vertices).expect("solver"),
        poses: (0..FRAMES).map(object_pose).collect(),
        left: (0..FRAMES).map(predicted_left).collect(),
        right: (0..FRAMES).map(predicted_right).collect(),
        gt: (0..FRAMES)
            .map(|t| GT_SPANS.iter().any(|(s, e)| (*s..*e).contains(&t)))
            .collect(),
    }
}

/// The default hysteresis mode without the free-palm stance prior: the
/// tests of the hold rules check that a free palm follows the prediction.
fn without_stance() -> ContactMode {
    ContactMode::Hysteresis(HysteresisConfig {
        free_stance: 0.0,
        ..HysteresisConfig::default()
    })
}

fn f1(pred: &[bool], gt: &[bool]) -> f32 {
    let tp = pred.iter().zip(gt).filter(|(p, g)| **p && **g).count() as f32;
    let fp = pred.iter().zip(gt).filter(|(p, g)| **p && !**g).count() as f32;
    let fn_ = pred.iter().zip(gt).filter(|(p, g)| !**p && **g).count() as f32;
    if tp == 0.0 {
        0.0
    } else {
        2.0 * tp / (2.0 * tp + fp + fn_)
    }
}

#[test]
fn hysteresis_labels_match_ground_truth() {
    let c = clip();
    // This clip's person grips the resting box half a second before each
    // lift, so static contacts are on (the default leaves them off: see
    // `a_hand_hovering_at_a_resting_object_is_pushed_clear`).
    let mode = ContactMode::Hysteresis(HysteresisConfig {
        static_contacts: true,
        ..HysteresisConfig::default()
    });
    let out = c
        .solver
        .solve(&mode, &c.poses, &c.left, &c.right)
        .expect("solve");
    let right: Vec<bool> = out.contacts.iter().map(|h| h.right).collect();
    let score = f1(&right, &c.gt);
    assert!(score > 0.9, "hysteresis F1 {score}");
    assert!(
        out.contacts.iter().all(|h| !h.left),
        "left palm never touches"
    );
    // The wobble during the carry does not break the contact ...
    assert!(right[75..95].iter().all(|r| *r));
    // ... which a plain 3 cm threshold does.
    let plain = c
        .solver
        .solve(&ContactMode::Off, &c.poses, &c.left, &c.right)
        .expect("off");
    assert!(plain.contacts[80..92].iter().any(|h| !h.right));
    assert_eq!(plain.right, c.right, "off mode leaves the palms alone");
}

#[test]
fn reference_mode_never_releases() {
    let c = clip();
    let reference = c
        .solver
        .solve(&ContactMode::Reference, &c.poses, &c.left, &c.right)
        .expect("reference");
    let hysteresis = c
        .solver
        .solve(&without_stance(), &c.poses, &c.left, &c.right)
        .expect("hysteresis");
    let ref_labels: Vec<bool> = reference.contacts.iter().map(|h| h.right).collect();
    let first = ref_labels
        .iter()
        .position(|r| *r)
        .expect("reference attaches");
    assert!(ref_labels[first..].iter().all(|r| *r), "reference releases");
    assert!(f1(&ref_labels, &c.gt) < 0.9);
    // While the person waits away from the box (150..165), the reference
    // palm stays on the box and the hysteresis palm follows the prediction.
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    let (q150, p150) = c.poses[150];
    let held = q150.inverse() * (reference.right[150] - p150);
    for t in 150..165 {
        let (q, p) = c.poses[t];
        // Rigidly attached: the same object-frame point, on the box ...
        assert!(
            (q.inverse() * (reference.right[t] - p) - held).length() < 1e-4,
            "frame {t}"
        );
        let on_box = vertices
            .iter()
            .map(|v| (q * *v + p).distance(reference.right[t]))
            .fold(f32::INFINITY, f32::min);
        assert!(
            on_box < REFERENCE_CONTACT_DISTANCE + 0.01,
            "frame {t}: {on_box} m off the box"
        );
        // ... while the person is far away.
        assert!(gt_right(t).distance(reference.right[t]) > 0.4);
        assert!(hysteresis.right[t].distance(c.right[t]) < 1e-4, "frame {t}");
        assert!(!hysteresis.contacts[t].right);
    }
}

#[test]
fn hysteresis_output_has_no_jumps_at_onset_or_release() {
    let c = clip();
    let out = c
        .solver
        .solve(&without_stance(), &c.poses, &c.left, &c.right)
        .expect("solve");
    let labels: Vec<bool> = out.contacts.iter().map(|h| h.right).collect();
    let correction = |t: usize| out.right[t] - c.right[t];
    let max_step = HysteresisConfig::default().max_blend_step + 0.02;
    for t in 1..FRAMES {
        let step = out.right[t].distance(out.right[t - 1]);
        if labels[t - 1] && labels[t] {
            // Attached: the palm moves exactly with the box.
            let (q0, p0) = c.poses[t - 1];
            let (q1, p1) = c.poses[t];
            let carried = q1 * (q0.inverse() * (out.right[t - 1] - p0)) + p1;
            assert!(carried.distance(out.right[t]) < 1e-4, "frame {t}");
        } else {
            // Free, easing, onset or release: the correction (output minus
            // prediction) changes by at most the contact ease's
            // `max_blend_step` plus the clearance ease's share (a push of at
            // most ~9 cm eased in over 7 frames with a smoothstep: 2 cm) a
            // frame, so the output never steps further beyond the
            // prediction's own step (4.5 cm a frame is 1.35 m/s).
            let dc = (correction(t) - correction(t - 1)).length();
            assert!(dc <= max_step, "frame {t}: correction jumps {dc} m");
            let pred_step = c.right[t].distance(c.right[t - 1]);
            assert!(step <= pred_step + max_step, "frame {t}: step {step}");
        }
    }
    // It is a real correction, eased out completely after the release.
    let release = (1..FRAMES)
        .find(|t| labels[t - 1] && !labels[*t])
        .expect("a release");
    assert!(
        correction(release - 1).length() > 0.005,
        "nothing to ease out"
    );
    assert!(
        correction(release + 30).length() < 1e-4,
        "ease-out did not finish"
    );
    // While attached, the palm keeps its place on the box's surface (the
    // travel hold, since the box is carried across the room) ...
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    for (start, end) in spans(&labels) {
        let (q0, p0) = c.poses[start];
        let held = q0.inverse() * (out.right[start] - p0);
        let gap = vertices
            .iter()
            .map(|v| v.distance(held))
            .fold(f32::INFINITY, f32::min);
        assert!(gap < 1e-3, "held {gap} m off the box");
        for t in start..end {
            let (q, p) = c.poses[t];
            assert!(
                (q.inverse() * (out.right[t] - p) - held).length() < 1e-4,
                "frame {t}"
            );
        }
    }
    // ... and, without the travel hold, at the predicted grip.
    let mode = ContactMode::Hysteresis(HysteresisConfig {
        travel_hold: false,
        ..HysteresisConfig::default()
    });
    let own = c
        .solver
        .solve(&mode, &c.poses, &c.left, &c.right)
        .expect("solve");
    let labels: Vec<bool> = own.contacts.iter().map(|h| h.right).collect();
    for (start, _) in spans(&labels) {
        let (q0, p0) = c.poses[start];
        let held = q0.inverse() * (own.right[start] - p0);
        assert!(held.distance(GRIP) < 0.02, "held at {held}, grip {GRIP}");
    }
}

fn spans(labels: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (t, l) in labels.iter().chain([&false]).enumerate() {
        match (start, *l) {
            (None, true) => start = Some(t),
            (Some(s), false) => {
                out.push((s, t));
                start = None;
            }
            _ => {}
        }
    }
    out
}

#[test]
fn reference_mode_equals_the_released_formula() {
    // process_hand_foot_contact_jpos: v* = nearest vertex at t0, d = p(t0) -
    // v*(t0), p(t) = v*(t) + R_t R_t0^-1 d for t > t0.
    let c = clip();
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    let out = c
        .solver
        .solve(&ContactMode::Reference, &c.poses, &c.left, &c.right)
        .expect("solve");
    let moved = |t: usize, v: Vec3| c.poses[t].0 * v + c.poses[t].1;
    let nearest = |t: usize, p: Vec3| {
        vertices
            .iter()
            .map(|v| (moved(t, *v).distance(p), *v))
            .fold(
                (f32::INFINITY, Vec3::ZERO),
                |a, b| if b.0 < a.0 { b } else { a },
            )
    };
    let t0 = (0..FRAMES)
        .find(|t| nearest(*t, c.right[*t]).0 < REFERENCE_CONTACT_DISTANCE)
        .expect("contact");
    let v_star = nearest(t0, c.right[t0]).1;
    let d = c.right[t0] - moved(t0, v_star);
    let r0_inv = c.poses[t0].0.inverse();
    assert_eq!(out.right[t0], c.right[t0], "t0 itself is unchanged");
    for t in 0..t0 {
        assert_eq!(out.right[t], c.right[t]);
    }
    for t in t0 + 1..FRAMES {
        let want = moved(t, v_star) + c.poses[t].0 * (r0_inv * d);
        assert!(out.right[t].distance(want) < 1e-5, "frame {t}");
    }
    assert_eq!(out.left, c.left, "the far left palm is never attached");
}

#[test]
fn distances_are_to_the_nearest_vertex() {
    let c = clip();
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    let out = c
        .solver
        .solve(&ContactMode::Off, &c.poses, &c.left, &c.right)
        .expect("solve");
    for t in (0..FRAMES).step_by(7) {
        let (q, p) = c.poses[t];
        let brute = vertices
            .iter()
            .map(|v| (q * *v + p).distance(c.right[t]))
            .fold(f32::INFINITY, f32::min);
        assert!((out.right_distance[t] - brute).abs() < 1e-5);
    }
}

#[test]
fn bad_input_is_an_error() {
    let c = clip();
    assert!(matches!(
        c.solver
            .solve(&ContactMode::default(), &c.poses, &c.left[1..], &c.right),
        Err(ContactError::LengthMismatch { .. })
    ));
    let bad = ContactMode::Hysteresis(HysteresisConfig {
        exit_distance: 0.01,
        ..Default::default()
    });
    assert!(matches!(
        c.solver.solve(&bad, &c.poses, &c.left, &c.right),
        Err(ContactError::InvalidConfig { .. })
    ));
    let mut right = c.right.clone();
    right[3].x = f32::NAN;
    assert!(matches!(
        c.solver
            .solve(&ContactMode::Reference, &c.poses, &c.left, &right),
        Err(ContactError::NonFinitePalm {
            hand: "right",
            frame: 3
        })
    ));
    assert!(matches!(
        ContactSolver::new(&[]),
        Err(ContactError::EmptyMesh)
    ));
    let empty = c
        .solver
        .solve(&ContactMode::default(), &[], &[], &[])
        .expect("no frames");
    assert!(empty.contacts.is_empty());
}

#[test]
fn a_palm_within_reach_of_a_moving_object_holds_it_on_the_surface() {
    let c = clip();
    // Palms carried with the box, `x` metres out from the gripped face.
    let beside_grip = |x: f32| -> Vec<Vec3> {
        (0..FRAMES)
            .map(|t| on_box(t, GRIP + Vec3::new(x, 0.0, 0.0)))
            .collect()
    };
    // A prediction that stops 12 cm short of the gripped face all along.
    let short = beside_grip(0.12);
    let far = beside_grip(0.6);
    let out = c
        .solver
        .solve(&without_stance(), &c.poses, &far, &short)
        .expect("solve");
    let moving = |t: usize| c.poses[t.saturating_sub(1)] != c.poses[(t + 1).min(FRAMES - 1)];
    // Held while the box is carried, free while it rests.
    for t in [70, 90, 215] {
        assert!(moving(t) && out.contacts[t].right, "frame {t}");
        let (q, p) = c.poses[t];
        let local = q.inverse() * (out.right[t] - p);
        let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
        let gap = vertices
            .iter()
            .map(|v| v.distance(local))
            .fold(f32::INFINITY, f32::min);
        assert!(
            gap < 1e-3,
            "frame {t}: the held palm is {gap} m off the mesh"
        );
    }
    // (The release eases over ~20 frames: the carried hold is the neutral
    // travel hold, some 40 cm from this prediction.)
    for t in [10, 150, 155] {
        assert!(!out.contacts[t].right, "frame {t}: the box rests");
        assert!(
            out.right[t].distance(short[t]) < 1e-5,
            "frame {t}: untouched"
        );
    }
    // Out of reach, with the other palm holding: never held, even while
    // the box moves.
    assert!(out.contacts.iter().all(|h| !h.left));
    // Both out of reach: someone moves the box, so the nearer palm holds it.
    let farther = beside_grip(0.9);
    let nearer = c
        .solver
        .solve(&ContactMode::default(), &c.poses, &far, &farther)
        .expect("solve");
    for t in [70, 90, 215] {
        assert!(nearer.contacts[t].left, "frame {t}: the nearer palm holds");
    }
    assert!(nearer.contacts.iter().all(|h| !h.right));
    assert!(!nearer.contacts[10].left, "the resting box is not held");
    // The rules can be turned off.
    let off = ContactMode::Hysteresis(HysteresisConfig {
        moving_reach: 0.0,
        moving_held_by_nearer: false,
        ..HysteresisConfig::default()
    });
    let plain = c.solver.solve(&off, &c.poses, &far, &short).expect("solve");
    assert!(plain.contacts.iter().all(|h| !h.right));
}

#[test]
fn hold_cost_prefers_palms_on_the_moving_object() {
    let c = clip();
    let solve = |left: &[Vec3], right: &[Vec3]| {
        c.solver
            .solve(&ContactMode::default(), &c.poses, left, right)
            .expect("solve")
    };
    let holding = solve(&c.left, &c.right);
    assert!(holding.object_moving.iter().any(|m| *m));
    assert!(
        !holding.object_moving.iter().all(|m| *m),
        "the box also rests"
    );
    // The same palms half a metre away while the box moves cost more; the
    // cost only looks at frames in which it moves.
    let away: Vec<Vec3> = c
        .right
        .iter()
        .map(|p| *p + Vec3::new(0.0, 0.5, 0.0))
        .collect();
    let far = solve(&c.left, &away);
    assert!(
        far.hold_cost() > holding.hold_cost() + 0.3,
        "{} vs {}",
        far.hold_cost(),
        holding.hold_cost()
    );
    let mut moved_at_rest = c.right.clone();
    for (t, p) in moved_at_rest.iter_mut().enumerate() {
        if !holding.object_moving[t] {
            *p += Vec3::new(0.0, 0.5, 0.0);
        }
    }
    let rest = solve(&c.left, &moved_at_rest);
    assert!((rest.hold_cost() - holding.hold_cost()).abs() < 1e-3);
}

#[test]
fn a_hand_hovering_at_a_resting_object_is_pushed_clear() {
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    let solver = ContactSolver::new(&vertices).expect("solver");
    // The box rests the whole clip; the right palm comes from half a metre
    // away to hover 2 cm off its +x face (frames 60..180) and leaves again.
    let pose = (Quat::from_rotation_z(0.4), Vec3::new(1.0, 0.5, 0.15));
    let poses = vec![pose; FRAMES];
    let hover = Vec3::new(0.22, 0.0, 0.05);
    let away = hover + Vec3::new(0.5, 0.0, 0.2);
    let keys = [
        (0, away),
        (30, away),
        (60, hover),
        (180, hover),
        (210, away),
    ];
    let right: Vec<Vec3> = (0..FRAMES)
        .map(|t| pose.0 * keyed(&keys, t, |a, b, w| a.lerp(b, w)) + pose.1)
        .collect();
    let left: Vec<Vec3> = right
        .iter()
        .map(|p| *p + Vec3::new(0.0, 2.0, 0.0))
        .collect();
    let out = solver
        .solve(&ContactMode::default(), &poses, &left, &right)
        .expect("solve");
    assert!(out.contacts.iter().all(|h| !h.left && !h.right));
    let gap = |p: Vec3| {
        let local = pose.0.inverse() * (p - pose.1);
        vertices
            .iter()
            .map(|v| v.distance(local))
            .fold(f32::INFINITY, f32::min)
    };
    let clearance = HysteresisConfig::default().clearance;
    assert!(clearance > 0.05, "clear of the 5 cm contact test");
    for t in 60..180 {
        assert!(
            gap(out.right[t]) >= clearance - 1e-4,
            "frame {t}: {} m from the box",
            gap(out.right[t])
        );
    }
    // Far frames are untouched and the push eases in and out.
    for t in (0..20).chain(225..FRAMES) {
        assert_eq!(out.right[t], right[t], "frame {t}");
    }
    for t in 1..FRAMES {
        let step = out.right[t].distance(out.right[t - 1]);
        assert!(step < 0.04, "frame {t}: the palm jumps {step} m");
    }
    // With static contacts on, the same hover is a contact instead.
    let holding = ContactMode::Hysteresis(HysteresisConfig {
        static_contacts: true,
        ..HysteresisConfig::default()
    });
    let held = solver
        .solve(&holding, &poses, &left, &right)
        .expect("solve");
    assert!(held.contacts[70..170].iter().all(|h| h.right));
}

#[test]
fn a_free_palm_hangs_at_the_side_of_a_person_behind_the_travelling_object() {
    let c = clip();
    let stance = |w: f32| {
        ContactMode::Hysteresis(HysteresisConfig {
            free_stance: w,
            ..HysteresisConfig::default()
        })
    };
    let plain = c
        .solver
        .solve(&stance(0.0), &c.poses, &c.left, &c.right)
        .expect("solve");
    let out = c
        .solver
        .solve(&stance(1.0), &c.poses, &c.left, &c.right)
        .expect("solve");
    assert_eq!(out.contacts, plain.contacts, "holds are decided as before");
    // Before the first carry the box rests at (1, 0, 0.15); it will travel
    // towards (1.8, 0.5). The person stands behind it on that line, the box's
    // horizontal radius (its half diagonal, 0.25 m) plus 0.3 m from its
    // centre, palms hanging 0.8 m up, 0.2 m to each side, 5 cm forward.
    let centre = Vec3::new(1.0, 0.0, 0.15);
    let forward = (Vec3::new(1.8, 0.5, 0.15) - centre).normalize();
    let left_of = Vec3::new(-forward.y, forward.x, 0.0);
    let root = centre - forward * 0.55;
    let hanging = |side: f32| {
        let p = root + forward * 0.05 + left_of * (0.2 * side);
        Vec3::new(p.x, p.y, 0.8)
    };
    for t in [0, 10, 25] {
        assert!(
            out.left[t].distance(hanging(1.0)) < 0.02,
            "frame {t}: left palm at {} not {}",
            out.left[t],
            hanging(1.0)
        );
        assert!(
            out.right[t].distance(hanging(-1.0)) < 0.02,
            "frame {t}: right palm at {} not {}",
            out.right[t],
            hanging(-1.0)
        );
    }
    // The left palm never holds, so it follows the person the whole clip: it
    // is never nearer the box than the stance puts it.
    assert!(out.contacts.iter().all(|h| !h.left));
    assert!(out.left_distance.iter().all(|d| d.is_finite()));
    // While the right palm holds the box nothing changes, and it reaches for
    // the box from the stance without a jump.
    for t in 60..110 {
        assert_eq!(out.right[t], plain.right[t], "frame {t}");
    }
    for t in 1..FRAMES {
        let step = out.right[t].distance(out.right[t - 1]);
        assert!(step < 0.08, "frame {t}: the right palm jumps {step} m");
    }
    // Halfway leaves the palm halfway.
    let half = c
        .solver
        .solve(&stance(0.5), &c.poses, &c.left, &c.right)
        .expect("solve");
    let mid = plain.left[0].lerp(hanging(1.0), 0.5);
    assert!(
        half.left[0].distance(mid) < 0.02,
        "{} vs {mid}",
        half.left[0]
    );

    // A box that only turns where it stands says nothing about where the
    // person is: the palms are left alone.
    let turning: Vec<(Quat, Vec3)> = (0..FRAMES)
        .map(|t| {
            (
                Quat::from_rotation_z(0.02 * t as f32),
                Vec3::new(1.0, 0.0, 0.15),
            )
        })
        .collect();
    let a = c
        .solver
        .solve(&stance(1.0), &turning, &c.left, &c.right)
        .expect("solve");
    let b = c
        .solver
        .solve(&stance(0.0), &turning, &c.left, &c.right)
        .expect("solve");
    assert_eq!((a.left, a.right), (b.left, b.right));

    let err = c
        .solver
        .solve(&stance(1.5), &c.poses, &c.left, &c.right)
        .unwrap_err();
    assert!(matches!(err, ContactError::InvalidConfig { .. }), "{err}");
}

#[test]
fn the_grip_comes_before_the_lift_and_lets_go_sooner_after_the_set_down() {
    // A box at rest, slid 0.6 m along +x over frames 60..100, at rest again;
    // the right palm sits 2 cm off its -x face throughout.
    let (vertices, _) = box_mesh(Vec3::new(0.4, 0.3, 0.3), 15);
    let solver = ContactSolver::new(&vertices).expect("solver");
    let n = 160;
    let x = |t: usize| 0.6 * smoothstep((t as f32 - 60.0) / 40.0);
    let poses: Vec<(Quat, Vec3)> = (0..n)
        .map(|t| (Quat::IDENTITY, Vec3::new(x(t), 0.0, 0.0)))
        .collect();
    let right: Vec<Vec3> = (0..n).map(|t| Vec3::new(x(t) - 0.22, 0.0, 0.15)).collect();
    let left: Vec<Vec3> = (0..n).map(|t| Vec3::new(x(t), 1.5, 1.0)).collect();
    let config = HysteresisConfig {
        free_stance: 0.0,
        ..HysteresisConfig::default()
    };
    let out = solver
        .solve(&ContactMode::Hysteresis(config), &poses, &left, &right)
        .expect("solve");
    // The frames where the box moves faster than the solver's threshold.
    let speed = |t: usize| (x(t + 1) - x(t - 1)) * config.frame_rate / 2.0;
    let moving: Vec<usize> = (1..n - 1)
        .filter(|&t| speed(t) > config.moving_speed)
        .collect();
    let (first, last) = (moving[0], moving[moving.len() - 1]);
    let held: Vec<usize> = (0..n).filter(|&t| out.contacts[t].right).collect();
    assert_eq!(
        (held[0], held[held.len() - 1]),
        (
            first - config.moving_margin_frames,
            last + config.release_margin_frames
        ),
        "held over {held:?}, moving {first}..={last}"
    );
    assert_eq!(held.len(), held[held.len() - 1] - held[0] + 1, "one span");
    assert!(config.release_margin_frames < config.moving_margin_frames);
}
