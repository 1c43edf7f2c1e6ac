//! Planned paths as GeoJSON in the map's CRS: QGIS and GDAL's `ogrinfo` read the `crs` member
//! (GeoJSON 2008), which RFC 7946 dropped when it fixed coordinates to WGS84; a map in UTM keeps
//! its metres this way, and `ogr2ogr -t_srs EPSG:4326` converts for tools that need RFC 7946.

use serde_json::{Value, json};

use crate::georef::Crs;

/// One line feature: its vertices in map coordinates and its properties.
pub struct LineFeature<'a> {
    /// Written as the `name` property, over any `name` in `properties`.
    pub name: &'a str,
    /// Vertices (x, y) in the map's CRS units (easting and northing for UTM).
    pub points: &'a [(f64, f64)],
    /// The feature's other properties: a JSON object (`name` is added only to an object).
    pub properties: Value,
}

/// A FeatureCollection of line features (each a LineString, or a MultiPoint when `points`
/// is set), in `crs`.
pub fn feature_collection(crs: &Crs, lines: &[LineFeature], points: &[LineFeature]) -> Value {
    let feature = |f: &LineFeature, kind: &str| {
        let coordinates: Vec<[f64; 2]> = f.points.iter().map(|&(x, y)| [x, y]).collect();
        let mut properties = f.properties.clone();
        if let Some(o) = properties.as_object_mut() {
            o.insert("name".into(), f.name.into());
        }
        json!({
            "type": "Feature",
            "properties": properties,
            "geometry": { "type": kind, "coordinates": coordinates },
        })
    };
    let features: Vec<Value> = lines
        .iter()
        .map(|f| feature(f, "LineString"))
        .chain(points.iter().map(|f| feature(f, "MultiPoint")))
        .collect();
    let mut fc = json!({ "type": "FeatureCollection", "features": features });
    if let Some(code) = crs.epsg {
        fc["crs"] = json!({
            "type": "name",
            "properties": { "name": format!("urn:ogc:def:crs:EPSG::{code}") },
        });
    }
    fc
}
