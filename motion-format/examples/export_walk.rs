//! Writes a synthetic walk carrying a box (120 frames = 4 s unless a frame
//! count is given) in every format this crate supports, into a directory:
//! `cargo run -p motion-format --example export_walk -- out/ [FRAMES]`.

use std::fs::File;
use std::path::PathBuf;

use motion_format::{Skeleton, synthetic};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| ".".to_owned()));
    std::fs::create_dir_all(&dir)?;
    let frames = match std::env::args().nth(2) {
        Some(n) => n.parse()?,
        None => 120,
    };
    let motion = synthetic::walk_with_box(frames, 30.0, Skeleton::default_body(), 4)?;
    motion_format::write_json(&motion, &mut File::create(dir.join("walk.json"))?)?;
    motion_format::write_jsonl(&motion, &mut File::create(dir.join("walk.jsonl"))?)?;
    motion_format::write_glb(&motion, &mut File::create(dir.join("walk.glb"))?)?;
    motion_format::write_bvh(&motion, &mut File::create(dir.join("walk.bvh"))?)?;
    motion_format::write_npz(&motion, &mut File::create(dir.join("walk.npz"))?)?;
    println!("wrote walk.{{json,jsonl,glb,bvh,npz}} to {}", dir.display());
    Ok(())
}
