//! docs/guide.md stays true: its set-up lines make the links it names into the shared test
//! data, every command that draws a picture runs as written, and the picture it draws is
//! the one committed under docs/img/, byte for byte (the drawing is deterministic; after a
//! change to it, `MCUBE_BLESS=1` redraws them). The batch's contact-sheet screenshot is
//! Chromium's, not mcube's, and is only checked to be there.

use crate::util::*;
use std::path::Path;

#[test]
fn every_picture_of_the_guide_is_what_its_command_draws() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let guide = std::fs::read_to_string(root.join("docs/guide.md")).unwrap();
    let Some(testdata) = testdata("") else { return };
    let testdata = testdata.canonicalize().unwrap();
    let cli = Cli::new();
    // The set-up block: links and copies of the shared scans, made from the project root.
    let setup: Vec<&str> = guide
        .lines()
        .filter_map(|l| l.strip_prefix("    "))
        .filter(|l| l.starts_with("ln -s ") || l.starts_with("cp ") || l.starts_with("mv "))
        .collect();
    assert!(setup.len() >= 4, "the guide's set-up block: {setup:?}");
    for line in &setup {
        let command =
            line.split(" #").next().unwrap().replace("../shared/testdata", &testdata.display().to_string());
        let status = std::process::Command::new("sh")
            .arg("-c")
            .arg(&command)
            .current_dir(cli.dir.path())
            .status()
            .unwrap();
        assert!(status.success(), "the guide's set-up line fails: {line}");
    }
    let pictures: Vec<(&str, &str)> = guide
        .lines()
        .filter_map(|l| l.strip_prefix("    mcube "))
        .filter(|l| !l.starts_with("batch"))
        .filter_map(|l| {
            let name = l.split_whitespace().skip_while(|w| *w != "--preview").nth(1)?;
            Some((l, name))
        })
        .collect();
    assert!(pictures.len() >= 5, "{pictures:?}");
    let bless = std::env::var_os("MCUBE_BLESS").is_some();
    let mut shown = Vec::new();
    for (command, name) in &pictures {
        assert!(guide.contains(&format!("](img/{name})")), "the guide shows img/{name} above its command");
        let args: Vec<&str> = command.split_whitespace().collect();
        let run = cli.run(&args);
        assert_eq!(run.code, 0, "{run}");
        let drawn = std::fs::read(cli.path(name)).unwrap();
        let committed = root.join("docs/img").join(name);
        if bless {
            std::fs::write(&committed, &drawn).unwrap();
        }
        let kept = std::fs::read(&committed).unwrap_or_default();
        assert!(
            kept == drawn,
            "docs/img/{name} is not what `mcube {command}` draws (MCUBE_BLESS=1 redraws it)"
        );
        shown.push(name.to_string());
    }
    // Every picture the guide shows is there, and none is left over.
    let mut referenced: Vec<String> =
        guide.split("](img/").skip(1).map(|rest| rest.split(')').next().unwrap().to_string()).collect();
    referenced.sort();
    let mut files: Vec<String> = std::fs::read_dir(root.join("docs/img"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(referenced, files, "docs/img/ holds exactly the guide's pictures");
    assert!(files.contains(&"contact-sheet.png".to_string()));
}
