//! The card's machine-readable twin: Croissant 1.0 JSON-LD metadata of the
//! release's tables (`croissant.json`), with each file's SHA-256.

use super::input::CardInput;
use super::sections::{citation_section, summary_section};
use crate::error::{Error, Result};
use std::path::Path;

fn sha256_file(path: &Path) -> Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let k = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn croissant_type(t: &arrow::datatypes::DataType) -> &'static str {
    use arrow::datatypes::DataType as D;
    match t {
        D::Utf8 | D::LargeUtf8 | D::Utf8View => "sc:Text",
        D::Float16 | D::Float32 | D::Float64 => "sc:Float",
        D::Boolean => "sc:Boolean",
        _ => "sc:Integer",
    }
}

/// The Croissant 1.0 JSON-LD description of the release's tables.
pub fn croissant(i: &CardInput) -> Result<String> {
    use serde_json::json;
    let context = json!({
        "@language": "en",
        "@vocab": "https://schema.org/",
        "citeAs": "cr:citeAs",
        "column": "cr:column",
        "conformsTo": "dct:conformsTo",
        "cr": "http://mlcommons.org/croissant/",
        "data": {"@id": "cr:data", "@type": "@json"},
        "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
        "dct": "http://purl.org/dc/terms/",
        "equivalentProperty": "cr:equivalentProperty",
        "examples": {"@id": "cr:examples", "@type": "@json"},
        "extract": "cr:extract",
        "field": "cr:field",
        "fileObject": "cr:fileObject",
        "fileProperty": "cr:fileProperty",
        "fileSet": "cr:fileSet",
        "format": "cr:format",
        "includes": "cr:includes",
        "isLiveDataset": "cr:isLiveDataset",
        "jsonPath": "cr:jsonPath",
        "key": "cr:key",
        "md5": "cr:md5",
        "parentField": "cr:parentField",
        "path": "cr:path",
        "rai": "http://mlcommons.org/croissant/RAI/",
        "recordSet": "cr:recordSet",
        "references": "cr:references",
        "regex": "cr:regex",
        "repeated": "cr:repeated",
        "replace": "cr:replace",
        "samplingRate": "cr:samplingRate",
        "sc": "https://schema.org/",
        "separator": "cr:separator",
        "source": "cr:source",
        "subField": "cr:subField",
        "transform": "cr:transform"
    });
    let mut distribution = Vec::new();
    let mut record_sets = Vec::new();
    for table in crate::release::SPLIT_TABLES {
        let rel = format!("corpus/{table}.parquet");
        let p = i.release_dir.join(&rel);
        if !p.is_file() {
            continue;
        }
        let size = std::fs::metadata(&p).map_err(|e| Error::io(&p, e))?.len();
        distribution.push(json!({
            "@type": "cr:FileObject",
            "@id": rel,
            "name": rel,
            "description": format!("the `{table}` table of the whole corpus"),
            "contentUrl": rel,
            "contentSize": format!("{size} B"),
            "encodingFormat": "application/x-parquet",
            "sha256": sha256_file(&p)?,
        }));
        let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
        let schema = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(|e| Error::invalid(p.display().to_string(), e.to_string()))?
            .schema()
            .clone();
        let fields: Vec<serde_json::Value> = schema
            .fields()
            .iter()
            .map(|fd| {
                json!({
                    "@type": "cr:Field",
                    "@id": format!("{table}/{}", fd.name()),
                    "name": fd.name(),
                    "dataType": croissant_type(fd.data_type()),
                    "source": {"fileObject": {"@id": rel}, "extract": {"column": fd.name()}},
                })
            })
            .collect();
        record_sets.push(json!({
            "@type": "cr:RecordSet",
            "@id": table,
            "name": table,
            "description": format!("rows of {table}.parquet (schemas/tables.md of facecorpus)"),
            "field": fields,
        }));
    }
    for f in i.splits {
        let p = i.release_dir.join(&f.path);
        let size = std::fs::metadata(&p).map_err(|e| Error::io(&p, e))?.len();
        distribution.push(json!({
            "@type": "cr:FileObject",
            "@id": f.path,
            "name": f.path,
            "description": format!("the `{}` split of the `{}` table ({} rows)", f.split, f.table, f.rows),
            "contentUrl": f.path,
            "contentSize": format!("{size} B"),
            "encodingFormat": "application/x-parquet",
            "sha256": sha256_file(&p)?,
        }));
    }
    let mut keywords = vec![
        "3D faces",
        "dense correspondence",
        "mesh registration",
        "biometrics",
    ];
    if i.synthetic() {
        keywords.push("synthetic");
    }
    let mut doc = json!({
        "@context": context,
        "@type": "sc:Dataset",
        "conformsTo": "http://mlcommons.org/croissant/1.0",
        "name": i.pretty_name(),
        "description": summary_section(i)?.replace("**", ""),
        "version": i.version,
        "license": i.license(),
        "keywords": keywords,
        "isLiveDataset": false,
        "citeAs": citation_section(i),
        "distribution": distribution,
        "recordSet": record_sets,
    });
    if let Some(h) = &i.meta.homepage {
        doc["url"] = json!(h);
    }
    if let Some(d) = &i.meta.date {
        doc["datePublished"] = json!(d);
    }
    doc["rai:dataCollection"] = json!(if i.synthetic() {
        "Procedurally generated by the facecorpus synthetic face generator and scanned by its virtual laser scanner; no real subjects."
    } else {
        "Face scans from the sources named in the data card, registered to one reference face by facecorpus (landmark TPS, refit and normal-ray ICP)."
    });
    doc["rai:personalSensitiveInformation"] = json!(if i.synthetic() {
        "None: synthetic faces. A corpus built the same way from real scans would hold face geometry, which is biometric data."
    } else {
        "Face geometry is biometric data: it can identify the subjects. Use it only within the sources' terms and the subjects' consent."
    });
    if !i.meta.authors.is_empty() {
        doc["creator"] = i
            .meta
            .authors
            .iter()
            .map(|a| json!({"@type": "sc:Person", "name": a}))
            .collect();
    }
    serde_json::to_string_pretty(&doc).map_err(|e| Error::invalid("croissant.json", e.to_string()))
}
