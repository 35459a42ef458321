//! Matrix layouts shared by the formats: row-major 3×4 and 4×4 blocks, with
//! the layout check of arkit.md section 12 (a row-major 4×4 ends in
//! 0 0 0 1; a column-major one has zeros at 3, 7 and 11).

use glam::{DMat3, DVec3};

use super::PoseLogError;

/// Tolerance on the constant last row of a 4×4 pose.
const LAST_ROW_EPS: f64 = 1e-4;

/// Rotation and translation of a row-major 3×4 block
/// `r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz`.
pub(crate) fn rows_3x4(m: &[f64; 12]) -> (DMat3, DVec3) {
    let rotation = DMat3::from_cols_array(&[
        m[0], m[4], m[8], // column 0
        m[1], m[5], m[9], // column 1
        m[2], m[6], m[10], // column 2
    ]);
    (rotation, DVec3::new(m[3], m[7], m[11]))
}

/// Rotation and translation of a row-major 4×4 (16 numbers), checking that
/// the last row is 0 0 0 1 (non-finite values pass through, so that a NaN
/// pose is reported as tracking loss rather than a layout error).
pub(crate) fn row_major_4x4(
    file: &str,
    row: usize,
    m: &[f64],
) -> Result<(DMat3, DVec3), PoseLogError> {
    let Ok(m16) = <&[f64; 16]>::try_from(m) else {
        return Err(PoseLogError::BadRotation {
            file: file.to_string(),
            line: row,
            detail: format!("expected 16 numbers (4×4, row-major), found {}", m.len()),
        });
    };
    let last = [m16[12], m16[13], m16[14], m16[15]];
    let finite = m16.iter().all(|v| v.is_finite());
    let ok = last
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .all(|(v, want)| (v - want).abs() < LAST_ROW_EPS);
    if finite && !ok {
        let column_major = [m16[3], m16[7], m16[11]]
            .iter()
            .all(|v| v.abs() < LAST_ROW_EPS);
        return Err(PoseLogError::BadRotation {
            file: file.to_string(),
            line: row,
            detail: format!(
                "last row is {last:?}, expected [0, 0, 0, 1]{}",
                if column_major {
                    "; the matrix looks column-major (transposed)"
                } else {
                    ""
                }
            ),
        });
    }
    let mut block = [0.0; 12];
    block.copy_from_slice(&m16[..12]);
    Ok(rows_3x4(&block))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_blocks_put_translation_in_the_last_column() {
        let m = [
            0.0, -1.0, 0.0, 1.0, //
            1.0, 0.0, 0.0, 2.0, //
            0.0, 0.0, 1.0, 3.0, //
            0.0, 0.0, 0.0, 1.0,
        ];
        let (r, t) = row_major_4x4("f", 1, &m).unwrap();
        assert_eq!(t, DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(r * DVec3::X, DVec3::Y);
    }

    #[test]
    fn transposed_matrices_are_reported_as_column_major() {
        let m = [
            1.0, 0.0, 0.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, 1.0, 0.0, //
            1.0, 2.0, 3.0, 1.0,
        ];
        let err = row_major_4x4("f", 7, &m).unwrap_err();
        assert!(
            matches!(&err, PoseLogError::BadRotation { line: 7, detail, .. } if detail.contains("column-major")),
            "{err}"
        );
    }
}
