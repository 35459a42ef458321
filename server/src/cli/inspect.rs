//! `omomo inspect PATH [--mesh MESH] [--offset OFFSET.json] [--format NAME]
//! [--camera-axes gl|cv] [--json] [--track-out FILE]`: parse a capture and
//! print its report, optionally writing the object track.

use std::path::{Path, PathBuf};

use anyhow::Context;
use capture_format::poselog::CameraAxes;
use capture_format::{
    CaptureOptions, InputFiles, MeshFrame, ObjectMesh, ParseOptions, PoseLogFormat, UpAxis,
    ZipLimits, build_capture, load_capture, object_track_to_json, parse_pose_log_with,
    parse_rig_offset,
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
    /// The mesh file's up axis: `auto` (default), `y` or `z`.
    #[arg(long, default_value = "auto")]
    pub mesh_up: String,
    /// Force a pose-log format instead of detecting it (e.g. `stray`, `ios-logger`).
    #[arg(long)]
    pub format: Option<String>,
    /// Read the pose log's rotations in these camera axes (`gl` or `cv`)
    /// instead of what the format documents or the data suggest (e.g. an old
    /// 7-column Stray log read the wrong way round).
    #[arg(long)]
    pub camera_axes: Option<String>,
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
    let mut options = CaptureOptions {
        format,
        floor_height: args.floor_height,
        ..CaptureOptions::default()
    };
    options.mesh.up_axis = UpAxis::from_option_name(&args.mesh_up).map_err(anyhow::Error::msg)?;
    let offset = args.offset.as_deref().map(read).transpose()?;
    options.camera_axes = args
        .camera_axes
        .as_deref()
        .map(CameraAxes::from_name)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let (track, report) = match &args.mesh {
        Some(path) => {
            let bytes = read(path)?;
            let capture = load_capture(
                &input,
                &file_name(path),
                &bytes,
                offset.as_deref(),
                &options,
            )?;
            (capture.track, capture.report)
        }
        None => {
            let pose_log = parse_pose_log_with(
                &input,
                &ParseOptions {
                    format,
                    camera_axes: options.camera_axes,
                },
            )?;
            let offset = offset
                .as_deref()
                .map(parse_rig_offset)
                .transpose()
                .context("reading the rig offset")?;
            // A single point at the object origin: the floor rule then puts
            // the origin on the floor at the first frame.
            let point = ObjectMesh {
                vertices: vec![glam::Vec3::ZERO],
                faces: Vec::new(),
            };
            let (track, mut report) = build_capture(
                &pose_log,
                &point,
                MeshFrame::INTERNAL,
                offset.as_ref(),
                &options,
            )?;
            report.warnings.push(
                "no mesh given: the floor is placed at the object origin's height in the first frame"
                    .to_string(),
            );
            (track, report)
        }
    };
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
