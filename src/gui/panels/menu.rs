//! The menu bar (with the dataset and Save as… fields) and the tool bar.

use super::super::actions::{Action, Setting};
use super::super::app::Workbench;
use super::super::command::Command;
use super::super::tools::ToolKind;
use super::super::view::ViewMode;
use super::command_button;

fn menu_item(out: &mut Vec<Action>, ui: &mut egui::Ui, command: Command) {
    let shortcut = command.shortcut_text(ui.ctx()).unwrap_or_default();
    let button = egui::Button::new(command.label()).shortcut_text(shortcut);
    if ui.add(button).on_hover_text(command.tooltip()).clicked() {
        out.push(Action::Command(command));
        ui.close();
    }
}

pub(super) fn menu_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            menu_item(out, ui, Command::OpenDataset);
            menu_item(out, ui, Command::SaveAs);
            ui.separator();
            menu_item(out, ui, Command::NewDataset);
            menu_item(out, ui, Command::AddSequence);
            ui.separator();
            menu_item(out, ui, Command::Import);
            menu_item(out, ui, Command::Export);
            menu_item(out, ui, Command::ExportSplit);
            ui.separator();
            menu_item(out, ui, Command::Quit);
        });
        ui.menu_button("Edit", |ui| {
            for c in [
                Command::Undo,
                Command::Redo,
                Command::DeleteSelection,
                Command::ToggleUncertain,
                Command::ToggleDragLock,
                Command::MarkDone,
                Command::CopyFromPrevious,
                Command::AcceptProposals,
                Command::DropProposals,
            ] {
                menu_item(out, ui, c);
            }
        });
        ui.menu_button("Go", |ui| {
            for c in [
                Command::NextFrame,
                Command::PreviousFrame,
                Command::FirstFrame,
                Command::LastFrame,
                Command::NextUnfinished,
                Command::NextUnsure,
            ] {
                menu_item(out, ui, c);
            }
        });
        ui.menu_button("View", |ui| {
            for mode in ViewMode::ALL {
                menu_item(out, ui, Command::View(mode));
            }
            for c in [
                Command::ToggleOverlay,
                Command::ZoomFit,
                Command::ZoomOneToOne,
                Command::ZoomIn,
                Command::ZoomOut,
            ] {
                menu_item(out, ui, c);
            }
        });
        ui.menu_button("Model", |ui| {
            menu_item(out, ui, Command::RunModelOnFrame);
            menu_item(out, ui, Command::RunModelOnSequence);
            ui.separator();
            menu_item(out, ui, Command::LoadModel);
            menu_item(out, ui, Command::UseBuiltinModel);
            ui.separator();
            menu_item(out, ui, Command::TrainModel);
            menu_item(out, ui, Command::ModelsOfDataset);
            ui.separator();
            menu_item(out, ui, Command::TogglePredictions);
        });
        ui.menu_button("Review", |ui| {
            for c in [
                Command::ToggleReview,
                Command::FoldReviewPanel,
                Command::ToggleGallery,
                Command::NextReviewMap,
                Command::OpenPredictions,
                Command::BestCutOff,
                Command::NextError,
                Command::PreviousError,
                Command::AcceptPrediction,
                Command::AcceptPredictionsOnFrame,
                Command::PredictionsAsProposals,
            ] {
                menu_item(out, ui, c);
            }
        });
        ui.menu_button("Maps", |ui| {
            for c in [
                Command::ToggleMaps,
                Command::OpenMapA,
                Command::OpenMapB,
                Command::BuildMapFromAnnotations,
                Command::BuildMapFromPredictions,
            ] {
                menu_item(out, ui, c);
            }
        });
        ui.menu_button("Help", |ui| menu_item(out, ui, Command::ShowHelp));
        ui.separator();
        let mut path = app.inputs.path.clone();
        ui.add(
            egui::TextEdit::singleline(&mut path)
                .hint_text("dataset folder")
                .desired_width(220.0),
        )
        .on_hover_text("Type a dataset folder and press Open (no file dialog needed)");
        if ui.button("Open").clicked() {
            out.push(Action::Command(Command::OpenDataset));
        }
        let mut save_as = app.inputs.save_as.clone();
        ui.add(
            egui::TextEdit::singleline(&mut save_as)
                .hint_text("new folder for Save as…")
                .desired_width(160.0),
        );
        if path != app.inputs.path {
            out.push(Action::Set(Setting::DatasetPath(path)));
        }
        if save_as != app.inputs.save_as {
            out.push(Action::Set(Setting::SaveAsPath(save_as)));
        }
    });
}

/// The tool bar; it wraps onto a second line where the window is narrow.
pub(super) fn toolbar_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    ui.horizontal_wrapped(|ui| {
        for (command, kind) in [
            (Command::PointTool, ToolKind::Point),
            (Command::PolygonTool, ToolKind::Polygon),
            (Command::SelectTool, ToolKind::Select),
        ] {
            let tip = format!(
                "{} ({})",
                command.tooltip(),
                command.shortcut_text(ui.ctx()).unwrap_or_default()
            );
            if ui
                .selectable_label(app.tool() == kind, command.label())
                .on_hover_text(tip)
                .clicked()
            {
                out.push(Action::Command(command));
            }
        }
        ui.separator();
        command_button(out, ui, Command::Undo);
        command_button(out, ui, Command::Redo);
        ui.separator();
        command_button(out, ui, Command::PreviousFrame);
        command_button(out, ui, Command::NextFrame);
        ui.separator();
        command_button(out, ui, Command::ToggleUncertain);
        command_button(out, ui, Command::MarkDone);
        command_button(out, ui, Command::CopyFromPrevious);
        ui.separator();
        command_button(out, ui, Command::ZoomFit);
        command_button(out, ui, Command::ZoomOneToOne);
        command_button(out, ui, Command::ShowHelp);
    });
}
