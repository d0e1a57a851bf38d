//! Every user action as one [`Command`]: its label, tooltip and shortcut, read by the menus, the
//! buttons, the keyboard handler and the help window alike. Commands are collected while the UI
//! is drawn and applied once, after the frame (`app::Workbench::run_command`).

use egui::{Key, KeyboardShortcut, Modifiers};

use super::view::ViewMode;

/// One user action.
#[must_use]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Command {
    OpenDataset,
    SaveAs,
    Import,
    Export,
    ExportSplit,
    NewDataset,
    AddSequence,
    Undo,
    Redo,
    RedoAlt,
    NextFrame,
    PreviousFrame,
    FirstFrame,
    LastFrame,
    NextUnfinished,
    /// The unfinished frame of the sequence the model in use is least sure of.
    NextUnsure,
    PointTool,
    PolygonTool,
    SelectTool,
    /// Picks class n (1-based) of the dataset; with a selection, also sets its class.
    Class(u8),
    ToggleUncertain,
    DeleteSelection,
    ToggleDragLock,
    MarkDone,
    CopyFromPrevious,
    AcceptProposals,
    DropProposals,
    /// Show this picture of the frame.
    View(ViewMode),
    ToggleOverlay,
    RunModelOnFrame,
    RunModelOnSequence,
    LoadModel,
    UseBuiltinModel,
    TrainModel,
    ModelsOfDataset,
    TogglePredictions,
    ToggleReview,
    ToggleGallery,
    /// Folds the review panel to its header row, or unfolds it.
    FoldReviewPanel,
    NextReviewMap,
    OpenPredictions,
    BestCutOff,
    NextError,
    PreviousError,
    AcceptPrediction,
    AcceptPredictionsOnFrame,
    PredictionsAsProposals,
    ZoomFit,
    ZoomOneToOne,
    ZoomIn,
    ZoomOut,
    ToggleMaps,
    OpenMapA,
    OpenMapB,
    BuildMapFromAnnotations,
    BuildMapFromPredictions,
    ShowHelp,
    /// Closes the window (every edit is written first).
    Quit,
}

/// A shortcut with no modifiers.
const fn key(k: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::NONE, k)
}

const fn cmd(k: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::COMMAND, k)
}

const fn cmd_shift(k: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(
        Modifiers {
            alt: false,
            ctrl: false,
            shift: true,
            mac_cmd: false,
            command: true,
        },
        k,
    )
}

const fn shift(k: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::SHIFT, k)
}

const CLASS_KEYS: [Key; 9] = [
    Key::Num1,
    Key::Num2,
    Key::Num3,
    Key::Num4,
    Key::Num5,
    Key::Num6,
    Key::Num7,
    Key::Num8,
    Key::Num9,
];

impl Command {
    /// Every command, in the order of the help window.
    pub fn all() -> Vec<Command> {
        let mut all = vec![
            Self::OpenDataset,
            Self::SaveAs,
            Self::Import,
            Self::Export,
            Self::ExportSplit,
            Self::NewDataset,
            Self::AddSequence,
            Self::Undo,
            Self::Redo,
            Self::RedoAlt,
            Self::NextFrame,
            Self::PreviousFrame,
            Self::FirstFrame,
            Self::LastFrame,
            Self::NextUnfinished,
            Self::NextUnsure,
            Self::PointTool,
            Self::PolygonTool,
            Self::SelectTool,
        ];
        all.extend((1..=9).map(Self::Class));
        all.extend([
            Self::ToggleUncertain,
            Self::DeleteSelection,
            Self::ToggleDragLock,
            Self::MarkDone,
            Self::CopyFromPrevious,
            Self::AcceptProposals,
            Self::DropProposals,
        ]);
        all.extend(ViewMode::ALL.map(Self::View));
        all.extend([
            Self::ToggleOverlay,
            Self::RunModelOnFrame,
            Self::RunModelOnSequence,
            Self::LoadModel,
            Self::UseBuiltinModel,
            Self::TrainModel,
            Self::ModelsOfDataset,
            Self::TogglePredictions,
            Self::ToggleReview,
            Self::ToggleGallery,
            Self::FoldReviewPanel,
            Self::NextReviewMap,
            Self::OpenPredictions,
            Self::BestCutOff,
            Self::NextError,
            Self::PreviousError,
            Self::AcceptPrediction,
            Self::AcceptPredictionsOnFrame,
            Self::PredictionsAsProposals,
            Self::ZoomFit,
            Self::ZoomOneToOne,
            Self::ZoomIn,
            Self::ZoomOut,
            Self::ToggleMaps,
            Self::OpenMapA,
            Self::OpenMapB,
            Self::BuildMapFromAnnotations,
            Self::BuildMapFromPredictions,
            Self::ShowHelp,
            Self::Quit,
        ]);
        all
    }

    /// The label of menus and buttons (sentence case, `…` when it opens a dialog).
    pub fn label(self) -> String {
        match self {
            Self::OpenDataset => "Open dataset…".into(),
            Self::SaveAs => "Save as…".into(),
            Self::Import => "Import…".into(),
            Self::Export => "Export…".into(),
            Self::ExportSplit => "Export split…".into(),
            Self::NewDataset => "New dataset…".into(),
            Self::AddSequence => "Add sequence…".into(),
            Self::Undo => "Undo".into(),
            Self::Redo | Self::RedoAlt => "Redo".into(),
            Self::NextFrame => "Next frame".into(),
            Self::PreviousFrame => "Previous frame".into(),
            Self::FirstFrame => "First frame".into(),
            Self::LastFrame => "Last frame".into(),
            Self::NextUnfinished => "Next frame not done".into(),
            Self::NextUnsure => "Frame to annotate next".into(),
            Self::PointTool => "Point tool".into(),
            Self::PolygonTool => "Polygon tool".into(),
            Self::SelectTool => "Select tool".into(),
            Self::Class(n) => format!("Class {n}"),
            Self::ToggleUncertain => "Toggle uncertain".into(),
            Self::DeleteSelection => "Delete selected".into(),
            Self::ToggleDragLock => "Lock against drags".into(),
            Self::MarkDone => "Mark frame done".into(),
            Self::CopyFromPrevious => "Copy from previous frame".into(),
            Self::AcceptProposals => "Accept all proposals".into(),
            Self::DropProposals => "Drop proposals".into(),
            Self::View(mode) => mode.label().into(),
            Self::ToggleOverlay => "Ground-truth overlay".into(),
            Self::RunModelOnFrame => "Run model on frame".into(),
            Self::RunModelOnSequence => "Run model on sequence".into(),
            Self::LoadModel => "Load model…".into(),
            Self::UseBuiltinModel => "Use built-in model".into(),
            Self::TrainModel => "Train on this dataset…".into(),
            Self::ModelsOfDataset => "Models of this dataset…".into(),
            Self::TogglePredictions => "Show predictions".into(),
            Self::ToggleReview => "Review mode".into(),
            Self::ToggleGallery => "Error gallery".into(),
            Self::FoldReviewPanel => "Fold review panel".into(),
            Self::NextReviewMap => "Next review map".into(),
            Self::OpenPredictions => "Open predictions…".into(),
            Self::BestCutOff => "Best F1".into(),
            Self::NextError => "Next error".into(),
            Self::PreviousError => "Previous error".into(),
            Self::AcceptPrediction => "Accept prediction".into(),
            Self::AcceptPredictionsOnFrame => "Accept all on frame".into(),
            Self::PredictionsAsProposals => "Predictions as proposals".into(),
            Self::ZoomFit => "Zoom to fit".into(),
            Self::ZoomOneToOne => "Zoom 1:1".into(),
            Self::ZoomIn => "Zoom in".into(),
            Self::ZoomOut => "Zoom out".into(),
            Self::ToggleMaps => "Map view".into(),
            Self::OpenMapA => "Open map A…".into(),
            Self::OpenMapB => "Open map B…".into(),
            Self::BuildMapFromAnnotations => "Build map of this sequence".into(),
            Self::BuildMapFromPredictions => "Build map from predictions".into(),
            Self::ShowHelp => "Shortcuts".into(),
            Self::Quit => "Quit".into(),
        }
    }

    /// What the command does, for tooltips and the help window.
    pub fn tooltip(self) -> String {
        match self {
            Self::OpenDataset => "Open a dataset folder (or drop one on the window)".into(),
            Self::SaveAs => "Write the dataset in stemmark's format into a new folder".into(),
            Self::Import => {
                "Read annotations from LabelMe, COCO or CVAT files into the frames".into()
            }
            Self::Export => "Write the annotations as LabelMe, COCO or CVAT files".into(),
            Self::ExportSplit => {
                "Export training, validation and test splits of whole sequences, augmented as in \
                 the paper"
                    .into()
            }
            Self::NewDataset => {
                "Make a dataset for your own images: a folder, classes and the ground sampling \
                 distance"
                    .into()
            }
            Self::AddSequence => {
                "Add a sequence of your camera's RGB and NIR images to the open dataset, paired \
                 by name (shown before anything is written)"
                    .into()
            }
            Self::Undo => "Undo the last edit of this frame".into(),
            Self::Redo | Self::RedoAlt => "Redo the last undone edit of this frame".into(),
            Self::NextFrame => "Go to the next frame".into(),
            Self::PreviousFrame => "Go to the previous frame".into(),
            Self::FirstFrame => "Go to the first frame of the sequence".into(),
            Self::LastFrame => "Go to the last frame of the sequence".into(),
            Self::NextUnfinished => "Go to the next frame that is not done".into(),
            Self::NextUnsure => {
                "Go to the unfinished frame of this sequence the model is least sure of (most \
                 detections scored near the cut-off; run the model on the sequence first)"
                    .into()
            }
            Self::PointTool => "Click places a SEP of the current class; drag moves it".into(),
            Self::PolygonTool => {
                "Clicks add vertices; Enter or a click on the first vertex closes, Backspace \
                 removes the last, Esc cancels; drag vertices, click an edge to insert one"
                    .into()
            }
            Self::SelectTool => "Click or drag a box to select plants".into(),
            Self::Class(n) => format!("Use class {n} (and give it to the selected plants)"),
            Self::ToggleUncertain => "Mark the selected plants uncertain, or certain again".into(),
            Self::DeleteSelection => {
                "Delete the selected plants (or the vertex under the cursor)".into()
            }
            Self::ToggleDragLock => "Stop plants from moving when dragged by accident".into(),
            Self::MarkDone => "Set the frame's status to done".into(),
            Self::CopyFromPrevious => {
                "Propose the plants of the previous frame, moved by the shift estimated from NIR"
                    .into()
            }
            Self::AcceptProposals => "Add every proposal to the frame".into(),
            Self::DropProposals => "Forget the proposals".into(),
            Self::View(mode) => mode.tooltip().into(),
            Self::ToggleOverlay => "Show the ground-truth likelihood of this frame".into(),
            Self::RunModelOnFrame => {
                "Predict this frame's likelihood map and SEPs with the model, in the background"
                    .into()
            }
            Self::RunModelOnSequence => {
                "Predict every frame of this sequence with the model, in the background (with \
                 progress and cancel)"
                    .into()
            }
            Self::LoadModel => {
                "Use an ONNX model that follows stemmark's model contract (the path typed in the \
                 Model section, else a file dialog)"
                    .into()
            }
            Self::UseBuiltinModel => "Go back to the model that ships with stemmark".into(),
            Self::TrainModel => {
                "Teach the model this dataset's done and reviewed frames (the training package \
                 runs in the background, with its loss and validation AP), then use it"
                    .into()
            }
            Self::ModelsOfDataset => {
                "The models trained on this dataset, with their validation scores; switch to one \
                 in one click"
                    .into()
            }
            Self::TogglePredictions => {
                "Show the model's likelihood map and predicted SEPs over the frame".into()
            }
            Self::ToggleReview => {
                "Show where the predictions go wrong: true and false positives, false negatives, \
                 precision-recall curves and Table I"
                    .into()
            }
            Self::ToggleGallery => {
                "Crops of every false positive and false negative of the sequence, best scored \
                 first; click one to open it"
                    .into()
            }
            Self::FoldReviewPanel => {
                "Fold the review panel to its header row to give the image the room (the \
                 outcomes stay on the image), or unfold it"
                    .into()
            }
            Self::NextReviewMap => {
                "The map under the review's outcomes: prediction, ground truth, their \
                 difference, no map"
                    .into()
            }
            Self::OpenPredictions => {
                "Review a predictions folder written by stemmark predict or detect (the path \
                 typed in the review panel, else a folder dialog)"
                    .into()
            }
            Self::BestCutOff => {
                "Set the score cut-off where F1 is highest at the chosen distance".into()
            }
            Self::NextError => {
                "Go to the next false positive (best scored first) or false negative, zoomed on it"
                    .into()
            }
            Self::PreviousError => "Go to the previous error, zoomed on it".into(),
            Self::AcceptPrediction => {
                "Add the prediction under the pointer (else the best one left) as an annotated \
                 SEP, if no annotated SEP is within the distance"
                    .into()
            }
            Self::AcceptPredictionsOnFrame => {
                "Add every prediction above the cut-off with no annotated SEP within the distance"
                    .into()
            }
            Self::PredictionsAsProposals => {
                "Propose the predictions above the cut-off that no annotation explains, to accept \
                 one by one or all"
                    .into()
            }
            Self::ZoomFit => "Fit the image into the canvas".into(),
            Self::ZoomOneToOne => "One image pixel per screen pixel".into(),
            Self::ZoomIn => "Zoom in about the canvas centre".into(),
            Self::ZoomOut => "Zoom out about the canvas centre".into(),
            Self::ToggleMaps => {
                "Show landmark maps in metres: two maps compared, matched pairs, outliers, the \
                 footprint of the frame on screen; click a landmark to open its best frame"
                    .into()
            }
            Self::OpenMapA => {
                "Read the reference map A: a map.json written by stemmark landmarks (the path \
                 typed in the map view, else a file dialog)"
                    .into()
            }
            Self::OpenMapB => "Read map B, the map scored against map A".into(),
            Self::BuildMapFromAnnotations => {
                "Map the sequence on screen from its annotations into map A, as stemmark \
                 landmarks does"
                    .into()
            }
            Self::BuildMapFromPredictions => {
                "Map the sequence on screen from the predictions the review shows into map B".into()
            }
            Self::ShowHelp => "List every shortcut".into(),
            Self::Quit => "Close stemmark; every edit is saved first".into(),
        }
    }

    /// The keyboard shortcut, if the command has one.
    pub fn shortcut(self) -> Option<KeyboardShortcut> {
        Some(match self {
            Self::OpenDataset => cmd(Key::O),
            Self::SaveAs => cmd_shift(Key::S),
            Self::Import => cmd(Key::I),
            Self::Export => cmd_shift(Key::E),
            Self::ExportSplit => cmd(Key::E),
            Self::NewDataset => cmd(Key::N),
            Self::AddSequence => cmd_shift(Key::N),
            Self::Undo => cmd(Key::Z),
            Self::Redo => cmd_shift(Key::Z),
            Self::RedoAlt => cmd(Key::Y),
            Self::NextFrame => key(Key::N),
            Self::PreviousFrame => key(Key::P),
            Self::FirstFrame => key(Key::Home),
            Self::LastFrame => key(Key::End),
            Self::NextUnfinished => shift(Key::N),
            Self::NextUnsure => shift(Key::U),
            Self::PointTool => key(Key::D),
            Self::PolygonTool => key(Key::G),
            Self::SelectTool => key(Key::S),
            Self::Class(n) => key(*CLASS_KEYS.get(usize::from(n).checked_sub(1)?)?),
            Self::ToggleUncertain => key(Key::U),
            Self::DeleteSelection => key(Key::Delete),
            Self::ToggleDragLock => key(Key::L),
            Self::MarkDone => key(Key::M),
            Self::CopyFromPrevious => key(Key::C),
            Self::AcceptProposals => shift(Key::A),
            Self::DropProposals => shift(Key::X),
            Self::View(ViewMode::Rgb) => key(Key::F5),
            Self::View(ViewMode::Nir) => key(Key::F6),
            Self::View(ViewMode::Ndvi) => key(Key::F7),
            Self::View(ViewMode::Blend) => key(Key::F8),
            Self::ToggleOverlay => key(Key::O),
            Self::RunModelOnFrame => key(Key::R),
            Self::RunModelOnSequence => shift(Key::R),
            Self::LoadModel => cmd(Key::M),
            Self::UseBuiltinModel => cmd_shift(Key::M),
            Self::TrainModel => cmd(Key::T),
            Self::ModelsOfDataset => cmd_shift(Key::T),
            Self::TogglePredictions => shift(Key::O),
            Self::ToggleReview => key(Key::E),
            Self::ToggleGallery => shift(Key::E),
            Self::FoldReviewPanel => shift(Key::F),
            Self::NextReviewMap => key(Key::V),
            Self::OpenPredictions => cmd_shift(Key::O),
            Self::BestCutOff => shift(Key::B),
            Self::NextError => key(Key::CloseBracket),
            Self::PreviousError => key(Key::OpenBracket),
            Self::AcceptPrediction => key(Key::A),
            Self::AcceptPredictionsOnFrame => cmd_shift(Key::A),
            Self::PredictionsAsProposals => shift(Key::C),
            Self::ZoomFit => key(Key::F),
            Self::ZoomOneToOne => key(Key::Num0),
            Self::ZoomIn => key(Key::Equals),
            Self::ZoomOut => key(Key::Minus),
            Self::ToggleMaps => shift(Key::M),
            Self::OpenMapA => cmd(Key::K),
            Self::OpenMapB => cmd_shift(Key::K),
            Self::BuildMapFromAnnotations => key(Key::F9),
            Self::BuildMapFromPredictions => shift(Key::F9),
            Self::ShowHelp => key(Key::F1),
            Self::Quit => cmd(Key::Q),
        })
    }

    /// The shortcut as menus and the help window write it, with the key's symbol where it has
    /// one ("=", "−") instead of its name ("Equals", "Minus").
    pub fn shortcut_text(self, ctx: &egui::Context) -> Option<String> {
        self.shortcut().map(|s| shortcut_text(ctx, &s))
    }

    /// Whether the command is shown in the help window (the alternative redo key is listed
    /// with redo).
    pub fn is_listed(self) -> bool {
        !matches!(self, Self::RedoAlt)
    }

    /// Commands in the order their shortcuts must be tested: most modifiers first, since egui
    /// matches shift loosely (Ctrl+Shift+Z would also match Ctrl+Z).
    pub fn by_shortcut_specificity() -> Vec<(Command, KeyboardShortcut)> {
        let mut all: Vec<(Command, KeyboardShortcut)> = Self::all()
            .into_iter()
            .filter_map(|c| c.shortcut().map(|s| (c, s)))
            .collect();
        let weight = |m: Modifiers| {
            u8::from(m.shift) + u8::from(m.alt) + u8::from(m.command || m.ctrl || m.mac_cmd)
        };
        all.sort_by_key(|(_, s)| std::cmp::Reverse(weight(s.modifiers)));
        all
    }
}

/// `shortcut` as egui writes it, but with the key's symbol where it has one.
pub fn shortcut_text(ctx: &egui::Context, shortcut: &KeyboardShortcut) -> String {
    let text = ctx.format_shortcut(shortcut);
    let key = shortcut.logical_key;
    match text.strip_suffix(key.name()) {
        Some(modifiers) => format!("{modifiers}{}", key.symbol_or_name()),
        None => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn every_command_has_a_distinct_shortcut_and_a_label() {
        let mut seen = HashSet::new();
        for command in Command::all() {
            assert!(!command.label().is_empty());
            assert!(!command.tooltip().is_empty());
            let shortcut = command.shortcut().expect("every command has a shortcut");
            assert!(seen.insert(shortcut), "{command:?} reuses {shortcut:?}");
        }
    }

    #[test]
    fn keys_with_symbols_are_written_as_symbols() {
        let ctx = egui::Context::default();
        assert_eq!(Command::ZoomIn.shortcut_text(&ctx).as_deref(), Some("="));
        assert_eq!(Command::ZoomOut.shortcut_text(&ctx).as_deref(), Some("−"));
        assert_eq!(Command::Quit.shortcut_text(&ctx).as_deref(), Some("Ctrl+Q"));
    }

    #[test]
    fn shortcuts_with_shift_are_tested_first() {
        let order = Command::by_shortcut_specificity();
        let pos = |c| order.iter().position(|(x, _)| *x == c).unwrap();
        assert!(pos(Command::Redo) < pos(Command::Undo));
        assert!(pos(Command::NextUnfinished) < pos(Command::NextFrame));
        assert!(pos(Command::RunModelOnSequence) < pos(Command::RunModelOnFrame));
        assert!(pos(Command::TogglePredictions) < pos(Command::ToggleOverlay));
        assert!(pos(Command::UseBuiltinModel) < pos(Command::LoadModel));
    }
}
