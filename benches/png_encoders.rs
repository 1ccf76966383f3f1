//! The PNG encoder options on this project's own maze frames: microseconds and bytes per frame
//! for each DEFLATE level and row filter the `png` crate offers, every frame decoded back to its
//! pixels (and the time that takes). `cargo bench --bench png_encoders` prints the table docs/recording.md shows; with
//! `-- --dump DIR` it also writes the raw frames (`DIR/WxH.rgb`) and vsn's levels' PNG frames
//! end to end (`DIR/WxH-LEVEL.png-frames`), for measuring other compressors on them.

use std::time::Instant;

use png::{DeflateCompression, Filter};
use vsn::env::{Action, MazeConfig, MazeEnv};
use vsn::render::{Image, ImageCompression, RenderSettings};
use vsn::seed::{Draws, SeedTree};
use vsn::world::TestSetName;

/// `n` observations of a random walk through the first mazes of paper-s3 at `w`x`h`.
fn frames(w: usize, h: usize, n: usize) -> Vec<Image> {
    let testset = TestSetName::parse("paper-s3").expect("paper-s3 is a test set");
    let config = MazeConfig { observation: Some(RenderSettings::sized(w, h)), ..MazeConfig::paper(3) };
    let mut env = MazeEnv::new(config, testset.stream(0)).expect("the maze env builds");
    let mut rng = SeedTree::new(0).child("bench-png").stream();
    let mut last = env.reset();
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        out.extend(env.observation().cloned());
        if last.done {
            last = env.reset();
        } else if let Some(step) = env.step(Action::ALL[rng.randint(3) as usize]) {
            last = step;
        }
    }
    out
}

fn encode(image: &Image, deflate: DeflateCompression, filter: Filter) -> Vec<u8> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, image.width as u32, image.height as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_deflate_compression(deflate);
    encoder.set_filter(filter);
    let mut writer = encoder.write_header().expect("the header encodes");
    writer.write_image_data(&image.rgb).expect("the frame encodes");
    writer.finish().expect("the PNG closes");
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dump = args.iter().position(|a| a == "--dump").and_then(|i| args.get(i + 1)).map(std::path::PathBuf::from);
    let options: Vec<(String, DeflateCompression, Filter)> = {
        use DeflateCompression::{FdeflateUltraFast, Level};
        let mut o = vec![
            ("fdeflate, Up (Compression::Fastest)".to_string(), FdeflateUltraFast, Filter::Up),
            ("fdeflate, Adaptive (Compression::Fast)".to_string(), FdeflateUltraFast, Filter::Adaptive),
            ("fdeflate, Paeth".to_string(), FdeflateUltraFast, Filter::Paeth),
            ("fdeflate, Sub".to_string(), FdeflateUltraFast, Filter::Sub),
            ("fdeflate, MinEntropy".to_string(), FdeflateUltraFast, Filter::MinEntropy),
        ];
        for level in [1, 3, 6, 9] {
            for (name, filter) in [("Adaptive", Filter::Adaptive), ("Paeth", Filter::Paeth), ("Up", Filter::Up)] {
                let label = match (level, name) {
                    (6, "Adaptive") => " (Compression::Balanced)",
                    (9, "Adaptive") => " (Compression::High)",
                    _ => "",
                };
                o.push((format!("zlib level {level}, {name}{label}"), Level(level), filter));
            }
        }
        o
    };
    println!("| encoder | frame | encode µs/frame | decode µs/frame | bytes/frame | raw bytes/frame |");
    println!("|---|---|---:|---:|---:|---:|");
    for (w, h, n) in [(80, 60, 2000), (224, 224, 400)] {
        let frames = frames(w, h, n);
        if let Some(dir) = &dump {
            std::fs::create_dir_all(dir).expect("the dump folder is made");
            let raw: Vec<u8> = frames.iter().flat_map(|f| f.rgb.iter().copied()).collect();
            std::fs::write(dir.join(format!("{w}x{h}.rgb")), raw).expect("the raw frames are written");
        }
        let mut rows: Vec<(String, DeflateCompression, Filter)> = options.clone();
        for level in [ImageCompression::Fast, ImageCompression::Small] {
            let (deflate, filter) = level.settings();
            rows.push((format!("vsn --image-compression {}", level.name()), deflate, filter));
        }
        for (name, deflate, filter) in rows {
            let start = Instant::now();
            let encoded: Vec<Vec<u8>> = frames.iter().map(|f| encode(f, deflate, filter)).collect();
            let micros = start.elapsed().as_secs_f64() * 1e6 / n as f64;
            let start = Instant::now();
            let decoded: Vec<Image> =
                encoded.iter().map(|png| Image::from_png(png).expect("the frame decodes")).collect();
            let decode_micros = start.elapsed().as_secs_f64() * 1e6 / n as f64;
            assert!(decoded == frames, "{name}: lossless");
            if let (Some(dir), Some(level)) = (&dump, name.strip_prefix("vsn --image-compression ")) {
                std::fs::write(dir.join(format!("{w}x{h}-{level}.png-frames")), encoded.concat())
                    .expect("the PNG frames are written");
            }
            let bytes = encoded.iter().map(Vec::len).sum::<usize>() / n;
            println!("| {name} | {w}x{h} | {micros:.1} | {decode_micros:.1} | {bytes} | {} |", w * h * 3);
        }
    }
}
