//! `lamplight env-to-ktx2`: an environment map (.hdr, .exr or .ktx2) resampled to a KTX2
//! cube map of RGB9E5 or RGBA16F texels, with or without mips.

use super::CliError;
use clap::Args;
use lamplight::environment::Environment;
use lamplight::ktx2::{Cube, CubeFormat, MAX_FACE};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct EnvToKtx2Args {
    /// The environment to convert (.hdr, .exr or .ktx2).
    pub input: PathBuf,
    /// The KTX2 file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Texel format: rgb9e5 (E5B9G9R9_UFLOAT_PACK32) or rgba16f (R16G16B16A16_SFLOAT).
    #[arg(long, default_value = "rgb9e5", value_parser = parse_format)]
    pub format: CubeFormat,
    /// Side of each face; default half the equirect's width (twice its density, so the
    /// round trip back to an equirect on loading stays sharp).
    #[arg(long)]
    pub face: Option<u32>,
    /// Also store the box-filtered mip chain.
    #[arg(long)]
    pub mips: bool,
}

fn parse_format(s: &str) -> Result<CubeFormat, String> {
    CubeFormat::parse(s).ok_or_else(|| format!("unknown format `{s}`; one of: rgb9e5, rgba16f"))
}

pub fn run(a: EnvToKtx2Args) -> Result<(), CliError> {
    let env = Environment::load(&a.input, 1.0)?;
    for w in env.warnings() {
        eprintln!("warning: {w}");
    }
    let face = a.face.unwrap_or((env.width / 2).clamp(1, MAX_FACE));
    if face == 0 || face > MAX_FACE {
        return Err(CliError::Invalid(format!(
            "--face {face} is outside 1..={MAX_FACE}"
        )));
    }
    let cube = Cube::from_environment(&env, face);
    let bytes = lamplight::ktx2::encode(&cube, a.format, a.mips);
    lamplight::io::write_atomic(&a.out, &bytes).map_err(|source| CliError::Write {
        path: a.out.clone(),
        source,
    })?;
    println!(
        "{}: {face}x{face} cube, {:?}, {} bytes",
        a.out.display(),
        a.format,
        bytes.len()
    );
    Ok(())
}
