//! Orthophotos of any size, read by windows: a tiled or striped TIFF decodes only the chunks
//! a window touches, so `predict` streams a 32,768 px square image through a few tens of MiB.
//! Other formats (PNG, JPEG) are decoded whole, within the memory cap.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use image::RgbImage;
use tiff::decoder::{Decoder, DecodingResult};

use crate::MemoryCap;
use crate::error::{Error, Result};
use crate::georef::Georef;
use crate::geotiff::{georef_in, is_tiff, open_tiff, read_world_file};

/// An RGB orthophoto open for reading by windows.
pub struct Orthophoto {
    path: PathBuf,
    size: (usize, usize),
    georef: Option<Georef>,
    source: Source,
}

enum Source {
    Whole(RgbImage),
    Chunks(Box<Chunks>),
}

impl Orthophoto {
    /// Opens an image: its size and georeferencing (GeoTIFF tags or a world file), and, for a
    /// format that cannot be read by windows, its pixels (refused past `cap`).
    pub fn open(path: &Path, cap: MemoryCap) -> Result<Self> {
        if is_tiff(path)? {
            let mut dec = open_tiff(path, cap)?;
            let georef = match georef_in(&mut dec, path)? {
                Some(g) => Some(g),
                None => read_world_file(path)?,
            };
            let chunks = Chunks::new(dec, path, cap)?;
            return Ok(Self {
                path: path.to_path_buf(),
                size: chunks.size,
                georef,
                source: Source::Chunks(Box::new(chunks)),
            });
        }
        let reader = image::ImageReader::open(path)
            .map_err(|e| Error::io(path, e))?
            .with_guessed_format()
            .map_err(|e| Error::io(path, e))?;
        let (w, h) = reader.into_dimensions().map_err(|source| Error::Image {
            path: path.to_path_buf(),
            source,
        })?;
        cap.check(
            path,
            "decoding this image whole",
            u64::from(w) * u64::from(h) * 4,
            "save it as a tiled GeoTIFF (gdal_translate -co TILED=YES) to read it by windows",
        )?;
        let mut reader = image::ImageReader::open(path)
            .map_err(|e| Error::io(path, e))?
            .with_guessed_format()
            .map_err(|e| Error::io(path, e))?;
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(cap.bytes());
        reader.limits(limits);
        let img = reader
            .decode()
            .map_err(|source| Error::Image {
                path: path.to_path_buf(),
                source,
            })?
            .to_rgb8();
        Ok(Self {
            path: path.to_path_buf(),
            size: (w as usize, h as usize),
            georef: read_world_file(path)?,
            source: Source::Whole(img),
        })
    }

    /// (width, height) in pixels.
    pub fn size(&self) -> (usize, usize) {
        self.size
    }

    /// Where the image lies: its GeoTIFF tags, else a world file beside it; `None` if neither.
    pub fn georef(&self) -> Option<&Georef> {
        self.georef.as_ref()
    }

    /// The file it was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Pixels `x0..x0 + w` by `y0..y0 + h`, which must lie inside the image.
    pub fn window(&mut self, x0: usize, y0: usize, w: usize, h: usize) -> Result<RgbImage> {
        let (iw, ih) = self.size;
        if x0 + w > iw || y0 + h > ih {
            return Err(Error::Invalid(format!(
                "{}: window {w}x{h} at ({x0}, {y0}) passes the {iw}x{ih} image",
                self.path.display()
            )));
        }
        match &mut self.source {
            Source::Whole(img) => Ok(image::imageops::crop_imm(
                img, x0 as u32, y0 as u32, w as u32, h as u32,
            )
            .to_image()),
            Source::Chunks(c) => c.window(&self.path, x0, y0, w, h),
        }
    }

    /// The image shrunk by a whole factor so its longer side is at most `max_side`, read band by
    /// band (every `step`-th pixel of every `step`-th row): a picture of an orthophoto too large
    /// to hold. Returns it with the factor.
    pub fn preview(&mut self, max_side: usize) -> Result<(RgbImage, usize)> {
        let (w, h) = self.size;
        let step = w.max(h).div_ceil(max_side.max(1)).max(1);
        let (pw, ph) = (w.div_ceil(step), h.div_ceil(step));
        let mut out = RgbImage::new(pw as u32, ph as u32);
        for py in 0..ph {
            let row = self.window(0, py * step, w, 1)?;
            for px in 0..pw {
                out.put_pixel(px as u32, py as u32, *row.get_pixel((px * step) as u32, 0));
            }
        }
        Ok((out, step))
    }
}

/// The chunks (tiles or strips) of a TIFF, decoded on demand; those of the chunk rows a window
/// last touched are kept, since tile rows of a prediction overlap.
struct Chunks {
    dec: Decoder<BufReader<File>>,
    size: (usize, usize),
    chunk: (usize, usize),
    across: usize,
    channels: Channels,
    cache: HashMap<u32, Vec<u8>>,
}

#[derive(Clone, Copy)]
enum Channels {
    Gray,
    Rgb,
    Rgba,
}

impl Chunks {
    fn new(mut dec: Decoder<BufReader<File>>, path: &Path, cap: MemoryCap) -> Result<Self> {
        let tiff_err = |e: tiff::TiffError| Error::tiff(path, e);
        let (w, h) = dec.dimensions().map_err(tiff_err)?;
        let channels = match dec.colortype().map_err(tiff_err)? {
            tiff::ColorType::Gray(8) => Channels::Gray,
            tiff::ColorType::RGB(8) => Channels::Rgb,
            tiff::ColorType::RGBA(8) => Channels::Rgba,
            other => {
                return Err(Error::tiff(
                    path,
                    format!(
                        "colour type {other:?}: energymap reads 8-bit RGB, RGBA or grey \
                         orthophotos (gdal_translate -ot Byte converts)"
                    ),
                ));
            }
        };
        let planar = dec
            .find_tag_unsigned::<u16>(tiff::tags::Tag::PlanarConfiguration)
            .map_err(tiff_err)?
            .unwrap_or(1);
        if planar != 1 {
            return Err(Error::tiff(
                path,
                "bands stored as separate planes; re-save with -co INTERLEAVE=PIXEL",
            ));
        }
        let (cw, ch) = dec.chunk_dimensions();
        let (cw, ch) = (cw as usize, ch as usize);
        let per = match channels {
            Channels::Gray => 1,
            Channels::Rgb => 3,
            Channels::Rgba => 4,
        };
        cap.check(
            path,
            "one TIFF strip or tile",
            (cw as u64) * (ch as u64) * per,
            "save it tiled (gdal_translate -co TILED=YES) to read it by windows",
        )?;
        Ok(Self {
            dec,
            size: (w as usize, h as usize),
            chunk: (cw, ch),
            across: (w as usize).div_ceil(cw),
            channels,
            cache: HashMap::new(),
        })
    }

    fn window(
        &mut self,
        path: &Path,
        x0: usize,
        y0: usize,
        w: usize,
        h: usize,
    ) -> Result<RgbImage> {
        let (cw, ch) = self.chunk;
        let rows = y0 / ch..(y0 + h).div_ceil(ch);
        let cols = x0 / cw..(x0 + w).div_ceil(cw);
        let across = self.across as u32;
        self.cache
            .retain(|&i, _| (i / across) as usize >= rows.start);
        let mut out = RgbImage::new(w as u32, h as u32);
        for cr in rows {
            for cc in cols.clone() {
                let index = (cr * self.across + cc) as u32;
                if !self.cache.contains_key(&index) {
                    let bytes = match self
                        .dec
                        .read_chunk(index)
                        .map_err(|e| Error::tiff(path, e))?
                    {
                        DecodingResult::U8(v) => v,
                        _ => return Err(Error::tiff(path, "expected 8-bit samples")),
                    };
                    self.cache.insert(index, bytes);
                }
                let data = &self.cache[&index];
                // Decoded chunks come without the padding of edge tiles.
                let stride = self.dec.chunk_data_dimensions(index).0 as usize;
                let (cx0, cy0) = (cc * cw, cr * ch);
                let ys = y0.max(cy0)..(y0 + h).min(cy0 + ch).min(self.size.1);
                let xs = x0.max(cx0)..(x0 + w).min(cx0 + cw).min(self.size.0);
                for y in ys {
                    for x in xs.clone() {
                        let i = (y - cy0) * stride + (x - cx0);
                        let px = match self.channels {
                            Channels::Gray => [data[i]; 3],
                            Channels::Rgb => [data[3 * i], data[3 * i + 1], data[3 * i + 2]],
                            Channels::Rgba => [data[4 * i], data[4 * i + 1], data[4 * i + 2]],
                        };
                        out.put_pixel((x - x0) as u32, (y - y0) as u32, image::Rgb(px));
                    }
                }
            }
        }
        Ok(out)
    }
}
