//! Content hashes (xxh3-128, written `xxh3-128:<hex>`) and the fingerprint of a config: the hash of its
//! JSON form, so that any change of any key, including a key added with its default, changes it.

use serde::Serialize;
use xxhash_rust::xxh3::xxh3_128;

/// The hash of `bytes`, `xxh3-128:<32 hex digits>`.
pub fn hash_bytes(bytes: &[u8]) -> String {
    format!("xxh3-128:{:032x}", xxh3_128(bytes))
}

/// The fingerprint of any serialisable value: [`hash_bytes`] of its compact JSON (struct fields in
/// declaration order, maps as the value orders them — use `BTreeMap` for a stable order).
pub fn fingerprint<T: Serialize + ?Sized>(value: &T) -> String {
    match serde_json::to_vec(value) {
        Ok(bytes) => hash_bytes(&bytes),
        // Serialising plain config structs cannot fail; a value that does gets a fingerprint that matches
        // nothing recorded (it carries the clock), so the stage reruns rather than being skipped.
        Err(e) => format!(
            "unhashable:{e}:{}",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Cfg {
        a: u32,
        b: f64,
    }

    #[test]
    fn fingerprints_change_with_any_value_and_are_stable() {
        let f = fingerprint(&Cfg { a: 1, b: 0.5 });
        assert_eq!(f, fingerprint(&Cfg { a: 1, b: 0.5 }));
        assert_ne!(f, fingerprint(&Cfg { a: 2, b: 0.5 }));
        assert_ne!(f, fingerprint(&Cfg { a: 1, b: 0.25 }));
        assert!(f.starts_with("xxh3-128:") && f.len() == 9 + 32, "{f}");
        assert_eq!(hash_bytes(b""), format!("xxh3-128:{:032x}", xxh3_128(b"")));
    }
}
