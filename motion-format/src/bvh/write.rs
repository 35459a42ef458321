//! The BVH writer for [`HumanMotion`] (conventions in the [module doc](super)).

use std::io::{BufWriter, Write};

use glam::Vec3;

use super::euler_zxy;
use crate::error::MotionError;
use crate::motion::HumanMotion;
use crate::rotation::{rotation_z_up_to_y_up, z_up_to_y_up};
use crate::skeleton::{JOINT_COUNT, JOINT_NAMES, PARENTS, ROTATED_JOINT_COUNT, Skeleton};

/// Joints in depth-first declaration order (children in index order), the
/// order of the channels in every frame row.
fn depth_first_order() -> Vec<usize> {
    fn visit(j: usize, order: &mut Vec<usize>) {
        order.push(j);
        for child in (0..JOINT_COUNT).filter(|&c| PARENTS[c] == j as i32) {
            visit(child, order);
        }
    }
    let mut order = Vec::with_capacity(JOINT_COUNT);
    visit(0, &mut order);
    order
}

/// The End Site offset (internal frame) of a rotated joint without rotated
/// children: the palm for the wrists, the crown for the head, a toe tip for
/// the feet.
fn end_site_offset(skeleton: &Skeleton, joint: usize) -> Vec3 {
    let scale = skeleton.size_factor();
    match joint {
        20 => skeleton.rest_offsets[22],
        21 => skeleton.rest_offsets[23],
        15 => Vec3::new(0.0, 0.0, crate::skeleton::DEFAULT_HEAD_TO_CROWN_M * scale),
        // Feet (10, 11): the toe tip, 5 cm ahead of the ball of the foot.
        _ => Vec3::new(0.0, -0.05 * scale, 0.0),
    }
}

fn write_vec(out: &mut impl Write, v: Vec3) -> std::io::Result<()> {
    let mut text = String::new();
    for (k, x) in v.to_array().into_iter().enumerate() {
        if k > 0 {
            text.push(' ');
        }
        push_fixed(&mut text, f64::from(x), POSITION_DECIMALS);
    }
    out.write_all(text.as_bytes())
}

/// Decimals of positions and offsets (metres, so 1 µm).
const POSITION_DECIMALS: u32 = 6;
/// Decimals of Euler angles (degrees).
const ANGLE_DECIMALS: u32 = 4;

/// Appends `x` rounded to `decimals` places in fixed notation, through
/// integer formatting (several times faster than `{:.N}` float formatting,
/// which matters for 10-minute clips), never writing `-0`.
fn push_fixed(text: &mut String, x: f64, decimals: u32) {
    use std::fmt::Write as _;
    let scale = 10u64.pow(decimals);
    // Values are finite (HumanMotion::validate) and far below 2^63 / 10^6.
    let units = (x * scale as f64).round() as i64;
    if units < 0 {
        text.push('-');
    }
    let units = units.unsigned_abs();
    // Writing into a String cannot fail.
    let _ = if decimals == 0 {
        write!(text, "{units}")
    } else {
        write!(
            text,
            "{}.{:0width$}",
            units / scale,
            units % scale,
            width = decimals as usize
        )
    };
}

fn write_hierarchy(
    out: &mut impl Write,
    skeleton: &Skeleton,
    joint: usize,
    depth: usize,
) -> std::io::Result<()> {
    let indent = "\t".repeat(depth);
    if joint == 0 {
        writeln!(out, "ROOT {}", JOINT_NAMES[0])?;
    } else {
        writeln!(out, "{indent}JOINT {}", JOINT_NAMES[joint])?;
    }
    writeln!(out, "{indent}{{")?;
    write!(out, "{indent}\tOFFSET ")?;
    write_vec(out, z_up_to_y_up(skeleton.rest_offsets[joint]))?;
    writeln!(out)?;
    if joint == 0 {
        writeln!(
            out,
            "{indent}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        )?;
    } else {
        writeln!(out, "{indent}\tCHANNELS 3 Zrotation Xrotation Yrotation")?;
    }
    let children: Vec<usize> = (0..ROTATED_JOINT_COUNT)
        .filter(|&c| PARENTS[c] == joint as i32)
        .collect();
    for &child in &children {
        write_hierarchy(out, skeleton, child, depth + 1)?;
    }
    if children.is_empty() {
        writeln!(out, "{indent}\tEnd Site")?;
        writeln!(out, "{indent}\t{{")?;
        write!(out, "{indent}\t\tOFFSET ")?;
        write_vec(out, z_up_to_y_up(end_site_offset(skeleton, joint)))?;
        writeln!(out)?;
        writeln!(out, "{indent}\t}}")?;
    }
    writeln!(out, "{indent}}}")
}

/// Writes `motion` as BVH: y up, metres, ZXY Euler degrees, palms as the
/// wrists' End Sites (see the [module doc](super)).
pub fn write_bvh(motion: &HumanMotion, out: &mut impl Write) -> Result<(), MotionError> {
    motion.validate()?;
    let io = MotionError::io("writing bvh");
    let mut out = BufWriter::with_capacity(1 << 16, out);
    let order: Vec<usize> = depth_first_order()
        .into_iter()
        .filter(|&j| j < ROTATED_JOINT_COUNT)
        .collect();
    (|| -> std::io::Result<()> {
        writeln!(out, "HIERARCHY")?;
        write_hierarchy(&mut out, &motion.skeleton, 0, 0)?;
        writeln!(out, "MOTION")?;
        writeln!(out, "Frames: {}", motion.frame_count())?;
        writeln!(out, "Frame Time: {:.7}", 1.0 / f64::from(motion.fps))?;
        let mut line = String::with_capacity(1024);
        for (root, local) in motion.root_translation.iter().zip(&motion.local_rotations) {
            line.clear();
            for (k, x) in z_up_to_y_up(*root).to_array().into_iter().enumerate() {
                if k > 0 {
                    line.push(' ');
                }
                push_fixed(&mut line, f64::from(x), POSITION_DECIMALS);
            }
            for &j in &order {
                let (z, x, y) = euler_zxy(rotation_z_up_to_y_up(local[j]));
                for angle in [z, x, y] {
                    line.push(' ');
                    push_fixed(&mut line, angle.to_degrees(), ANGLE_DECIMALS);
                }
            }
            line.push('\n');
            out.write_all(line.as_bytes())?;
        }
        out.flush()
    })()
    .map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_notation_rounds_and_never_writes_negative_zero() {
        let mut text = String::new();
        for (x, d) in [
            (1.23456789, 6),
            (-0.00000004, 6),
            (-12.34566, 4),
            (0.5, 0),
            (-3.0, 2),
        ] {
            push_fixed(&mut text, x, d);
            text.push(' ');
        }
        assert_eq!(text, "1.234568 0.000000 -12.3457 1 -3.00 ");
    }

    #[test]
    fn depth_first_order_visits_parents_first() {
        let order = depth_first_order();
        assert_eq!(order.len(), JOINT_COUNT);
        assert_eq!(&order[..5], &[0, 1, 4, 7, 10]);
        for (k, &j) in order.iter().enumerate() {
            if let Some(p) = crate::skeleton::parent(j) {
                assert!(order[..k].contains(&p));
            }
        }
    }
}
