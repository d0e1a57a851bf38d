//! Model → Train on this dataset… through egui_kittest, with the real training package: the
//! built-in model runs on the sequence (its predictions cached in the dataset), the dialog trains
//! a few steps on A-W4 validated on B-W5, the new model is the one in use, runs on the sequence,
//! and review mode compares it with the built-in one (Compare with, preselected); Models of this
//! dataset lists it with its card and switches back and forth in one click.
//!
//! It needs a Python with the training package (torch): `STEMMARK_TEST_PYTHON` names it, as
//! `.ci/run` does once it has installed the package. Without it the test says so and passes
//! having checked only that the dialog refuses to start without a training sequence.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::{Path, PathBuf};

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use stemmark::gui::command::Command;
use stemmark::gui::review::SourceChoice;
use stemmark::gui::train::Role as SequenceRole;
use stemmark::gui::{Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};
use support::gui::{harness, wait_for};

fn dataset(dir: &Path) -> PathBuf {
    let root = dir.join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into(), "B-W5".into()],
        frames: 3,
        width: 480,
        height: 320,
        fields: Default::default(),
        name: "kittest-train".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &root, &|_, _| {}).unwrap();
    root
}

fn train_button<'h>(h: &'h Harness<'_, Workbench>) -> egui_kittest::Node<'h> {
    h.get_by_role_and_label(Role::Button, "Train")
}

/// A few UI frames: background work keeps asking for repaints, so never "until settled".
fn steps(h: &mut Harness<'_, Workbench>) {
    for _ in 0..3 {
        h.step();
    }
}

fn stemmark_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_stemmark"))
}

#[test]
fn train_on_this_dataset_trains_uses_and_compares_the_new_model() {
    let tmp = tempfile::tempdir().unwrap();
    let root = dataset(tmp.path());
    let before = support::snapshot(&root.join("sequences"));
    let mut app = Workbench::new(Source::Path(root.clone())).unwrap();
    app.set_training_program(stemmark_bin());
    let mut h = harness(app, 1400.0, 1000.0);
    let minutes = std::time::Duration::from_secs(600);
    wait_for(&mut h, "the dataset", minutes, |a| {
        !a.is_opening() && a.frame_on_screen()
    });

    // The dialog proposes A-W4 to train and B-W5 (the last with finished frames) to validate.
    h.state_mut().queue(Command::TrainModel);
    steps(&mut h);
    assert!(h.query_by_label("Train on this dataset").is_some());
    let roles = h.state().training().dialog.roles.clone();
    assert_eq!(
        roles,
        vec![
            ("A-W4".into(), SequenceRole::Train),
            ("B-W5".into(), SequenceRole::Validate)
        ]
    );
    assert_eq!(h.state().training().dialog.name, "model-1");
    assert_eq!(
        h.query_all_by_label("3 of 3").count(),
        2,
        "each sequence's finished frames"
    );
    assert!(
        h.query_by_label("about 4 min").is_some(),
        "300 steps at the 2-core CPU figure"
    );

    // Nothing to train on: refused in the dialog, nothing written.
    h.state_mut().train_dialog_mut().roles[0].1 = SequenceRole::Unused;
    steps(&mut h);
    assert!(train_button(&h).accesskit_node().is_disabled());
    h.state_mut().train_dialog_mut().roles[0].1 = SequenceRole::Train;
    steps(&mut h);

    let Some(python) = std::env::var_os("STEMMARK_TEST_PYTHON") else {
        eprintln!(
            "STEMMARK_TEST_PYTHON is not set: the training itself is not run (.ci/run sets it \
             after installing the training package)"
        );
        return;
    };

    // The built-in model on the sequence on screen first: what the new one is compared with.
    h.state_mut().queue(Command::RunModelOnSequence);
    wait_for(&mut h, "the built-in model's run", minutes, |a| {
        a.model().is_some() && a.model_run().is_none() && a.predicted_frames() == 3
    });
    let builtin = h.state().model().unwrap().origin.clone();

    let d = h.state_mut().train_dialog_mut();
    d.steps = 4;
    d.python = PathBuf::from(python).display().to_string();
    steps(&mut h);
    train_button(&h).click();
    steps(&mut h);
    assert!(
        h.state().training().running.is_some(),
        "{:?}",
        h.state().training().outcome
    );
    wait_for(&mut h, "the training", minutes, |a| {
        a.training().running.is_none()
    });
    let card = h
        .state()
        .training()
        .last_card
        .clone()
        .unwrap_or_else(|| panic!("no model: {:?}", h.state().training().outcome));
    assert_eq!(card.steps, 4);
    assert_eq!(card.train.sequences.keys().collect::<Vec<_>>(), ["A-W4"]);
    assert_eq!(
        card.validation.sequences.keys().collect::<Vec<_>>(),
        ["B-W5"]
    );
    assert!(!card.checkpoints.is_empty());
    let model_dir = root.join(".stemmark").join("models").join("model-1");
    let onnx = model_dir.join("model.onnx");
    for file in ["model.onnx", "card.json", "log.jsonl"] {
        assert!(model_dir.join(file).is_file(), "{file}");
    }

    // The new model is in use, runs on the sequence, and the review compares it with the
    // built-in model's cached predictions.
    wait_for(
        &mut h,
        "the new model's run and the comparison",
        minutes,
        |a| {
            a.model()
                .is_some_and(|m| m.origin == onnx.display().to_string())
                && a.model_run().is_none()
                && a.predicted_frames() == 3
                && a.comparison().is_some_and(|c| c.outcomes.is_some())
        },
    );
    let compare = h.state().comparison().unwrap().source;
    assert!(matches!(compare, SourceChoice::Folder(_)), "{compare:?}");
    steps(&mut h);
    assert!(
        h.query_all_by_label_contains("(before training)").count() > 0,
        "Compare with names the model before"
    );
    assert!(h.state().review_open());

    // Models of this dataset: the new model with its card; one click switches.
    h.state_mut().queue(Command::ModelsOfDataset);
    steps(&mut h);
    assert_eq!(h.state().training().models.len(), 1);
    assert!(h.query_by_label("model-1").is_some());
    h.get_by_label("Use").click();
    wait_for(&mut h, "the built-in model again", minutes, |a| {
        !a.is_model_busy() && a.model().is_some_and(|m| m.origin == builtin)
    });
    h.get_by_label("Use").click();
    wait_for(&mut h, "model-1 again", minutes, |a| {
        !a.is_model_busy()
            && a.model()
                .is_some_and(|m| m.origin == onnx.display().to_string())
    });
    // The annotations never changed.
    assert!(support::snapshot(&root.join("sequences")) == before);
}
