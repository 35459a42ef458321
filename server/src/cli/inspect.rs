//! `omomo inspect PATH [--mesh MESH] [--offset OFFSET.json] [--json] [--track-out FILE]`:
//! parse a capture and print its report, optionally writing the object track.

use std::path::{Path, PathBuf};

use anyhow::Context;
use capture_format::{
    CaptureOptions, InputFiles, ObjectMesh, PoseLogFormat, ZipLimits, build_capture, load_mesh,
    object_track_to_json, parse_pose_log, parse_rig_offset,
};

/// Flags of `omomo inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// Pose log: a file, an export folder or a zip.
    pub path: PathBuf,
    /// The object's mesh (OBJ, PLY, GLB/glTF); without it the floor is put
    /// at the object origin's height in the first frame.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Rig offset JSON (`T_obj_cam`).
    #[arg(long)]
    pub offset: Option<PathBuf>,
    /// Force a pose-log format instead of detecting it (e.g. `stray`, `ios-logger`).
    #[arg(long)]
    pub format: Option<String>,
    /// Floor height along up in the pose log's world, metres.
    #[arg(long)]
    pub floor_height: Option<f64>,
    /// Print the machine-readable JSON report instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write the object track (native pose-log JSON, object poses, z up).
    #[arg(long)]
    pub track_out: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let format = match &args.format {
        Some(name) => Some(PoseLogFormat::from_name(name).with_context(|| {
            format!("unknown format `{name}`; see `docs/capturing.md` for the list")
        })?),
        None => None,
    };
    let input = InputFiles::from_path(&args.path, &ZipLimits::default())
        .with_context(|| format!("reading {}", args.path.display()))?;
    let pose_log = parse_pose_log(&input, format)?;
    let options = CaptureOptions {
        format,
        floor_height: args.floor_height,
        ..CaptureOptions::default()
    };
    let (mesh, mesh_report, mut extra_warnings) = match &args.mesh {
        Some(path) => {
            let bytes = read(path)?;
            let (mesh, report) = load_mesh(&file_name(path), &bytes, &options.mesh)?;
            (mesh, Some(report), Vec::new())
        }
        None => (
            // A single point at the object origin: the floor rule then puts
            // the origin on the floor at the first frame.
            ObjectMesh {
                vertices: vec![glam::Vec3::ZERO],
                faces: Vec::new(),
            },
            None,
            vec!["no mesh given: the floor is placed at the object origin's height in the first frame".to_string()],
        ),
    };
    let offset = match &args.offset {
        Some(path) => Some(
            parse_rig_offset(&read(path)?)
                .with_context(|| format!("reading rig offset {}", path.display()))?,
        ),
        None => None,
    };
    let (track, mut report) = build_capture(&pose_log, &mesh, offset.as_ref(), &options)?;
    if let Some(mesh_report) = mesh_report {
        report
            .warnings
            .extend(mesh_report.warnings.iter().map(|w| format!("mesh: {w}")));
        report.mesh = Some(mesh_report);
    }
    report.warnings.append(&mut extra_warnings);
    if let Some(out) = &args.track_out {
        std::fs::write(out, object_track_to_json(&track))
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.to_json())?);
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}

fn read(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}
