//! One licence for the repository: the LICENSE file is the Apache License
//! 2.0, and every package's metadata says so (the workspace, each crate,
//! the Python and the TypeScript client), so what is published cannot
//! disagree with the repository.

use std::path::Path;

fn read(path: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn every_package_carries_the_repositorys_licence() {
    let license = read("LICENSE");
    assert!(
        license.trim_start().starts_with("Apache License") && license.contains("Version 2.0, January 2004"),
        "LICENSE is not the Apache License 2.0"
    );
    assert!(read("Cargo.toml").contains("\nlicense = \"Apache-2.0\"\n"), "the workspace's license");
    for entry in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("crates")).unwrap() {
        let manifest = entry.unwrap().path().join("Cargo.toml");
        let text = std::fs::read_to_string(&manifest).unwrap();
        assert!(
            text.contains("\nlicense.workspace = true\n"),
            "{} does not take the workspace's license",
            manifest.display()
        );
    }
    assert!(
        read("clients/python/pyproject.toml").contains("\nlicense = { text = \"Apache-2.0\" }\n"),
        "the Python client's"
    );
    let npm: serde_json::Value = serde_json::from_str(&read("clients/typescript/package.json")).unwrap();
    assert_eq!(npm["license"], "Apache-2.0", "the TypeScript client's");
}
