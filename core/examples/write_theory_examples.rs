//! Writes the theory input examples under `examples/` from the synthetic displacement model of
//! `hemoflux_core::theory::synthetic`: `cargo run -p hemoflux-core --example write_theory_examples`.
use serde_json::Value;
use std::fmt::Write as _;

/// Pretty JSON with every array of numbers on one line, so that tables read row by row.
fn pretty(v: &Value, indent: usize, out: &mut String) {
    let pad = "  ".repeat(indent);
    match v {
        Value::Array(items) if items.iter().all(|x| x.is_number()) => {
            let row: Vec<String> = items.iter().map(|x| x.to_string()).collect();
            let _ = write!(out, "[{}]", row.join(", "));
        }
        Value::Array(items) => {
            out.push_str("[\n");
            for (k, x) in items.iter().enumerate() {
                out.push_str(&pad);
                out.push_str("  ");
                pretty(x, indent + 1, out);
                out.push_str(if k + 1 < items.len() { ",\n" } else { "\n" });
            }
            let _ = write!(out, "{pad}]");
        }
        Value::Object(map) => {
            out.push_str("{\n");
            for (k, (key, x)) in map.iter().enumerate() {
                let _ = write!(out, "{pad}  {}: ", Value::String(key.clone()));
                pretty(x, indent + 1, out);
                out.push_str(if k + 1 < map.len() { ",\n" } else { "\n" });
            }
            let _ = write!(out, "{pad}}}");
        }
        other => out.push_str(&other.to_string()),
    }
}

fn main() -> std::io::Result<()> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    for (name, input) in hemoflux_core::theory::synthetic::examples() {
        let path = dir.join(name);
        let mut text = String::new();
        pretty(
            &serde_json::to_value(&input).expect("input serializes"),
            0,
            &mut text,
        );
        text.push('\n');
        std::fs::write(&path, text)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
