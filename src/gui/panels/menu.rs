//! The menu bar (with the dataset and Save as… fields) and the tool bar.

use super::super::actions::Action;
use super::super::app::Workbench;
use super::super::command::Command;
use super::super::tools::ToolKind;
use super::super::view::ViewMode;
use super::command_button;

fn menu_item(app: &mut Workbench, ui: &mut egui::Ui, command: Command) {
    let shortcut = command.shortcut_text(ui.ctx()).unwrap_or_default();
    let button = egui::Button::new(command.label()).shortcut_text(shortcut);
    if ui.add(button).on_hover_text(command.tooltip()).clicked() {
        app.actions.push(Action::Command(command));
        ui.close();
    }
}

pub(super) fn menu_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            menu_item(app, ui, Command::OpenDataset);
            menu_item(app, ui, Command::SaveAs);
            ui.separator();
            menu_item(app, ui, Command::NewDataset);
            menu_item(app, ui, Command::AddSequence);
            ui.separator();
            menu_item(app, ui, Command::Import);
            menu_item(app, ui, Command::Export);
            menu_item(app, ui, Command::ExportSplit);
            ui.separator();
            menu_item(app, ui, Command::Quit);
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
                menu_item(app, ui, c);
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
                menu_item(app, ui, c);
            }
        });
        ui.menu_button("View", |ui| {
            for mode in ViewMode::ALL {
                menu_item(app, ui, Command::View(mode));
            }
            for c in [
                Command::ToggleOverlay,
                Command::ZoomFit,
                Command::ZoomOneToOne,
                Command::ZoomIn,
                Command::ZoomOut,
            ] {
                menu_item(app, ui, c);
            }
        });
        ui.menu_button("Model", |ui| {
            menu_item(app, ui, Command::RunModelOnFrame);
            menu_item(app, ui, Command::RunModelOnSequence);
            ui.separator();
            menu_item(app, ui, Command::LoadModel);
            menu_item(app, ui, Command::UseBuiltinModel);
            ui.separator();
            menu_item(app, ui, Command::TrainModel);
            menu_item(app, ui, Command::ModelsOfDataset);
            ui.separator();
            menu_item(app, ui, Command::TogglePredictions);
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
                menu_item(app, ui, c);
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
                menu_item(app, ui, c);
            }
        });
        ui.menu_button("Help", |ui| menu_item(app, ui, Command::ShowHelp));
        ui.separator();
        ui.add(
            egui::TextEdit::singleline(&mut app.inputs.path)
                .hint_text("dataset folder")
                .desired_width(220.0),
        )
        .on_hover_text("Type a dataset folder and press Open (no file dialog needed)");
        if ui.button("Open").clicked() {
            app.actions.push(Action::Command(Command::OpenDataset));
        }
        ui.add(
            egui::TextEdit::singleline(&mut app.inputs.save_as)
                .hint_text("new folder for Save as…")
                .desired_width(160.0),
        );
    });
}

/// The tool bar; it wraps onto a second line where the window is narrow.
pub(super) fn toolbar_ui(app: &mut Workbench, ui: &mut egui::Ui) {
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
                app.actions.push(Action::Command(command));
            }
        }
        ui.separator();
        command_button(app, ui, Command::Undo);
        command_button(app, ui, Command::Redo);
        ui.separator();
        command_button(app, ui, Command::PreviousFrame);
        command_button(app, ui, Command::NextFrame);
        ui.separator();
        command_button(app, ui, Command::ToggleUncertain);
        command_button(app, ui, Command::MarkDone);
        command_button(app, ui, Command::CopyFromPrevious);
        ui.separator();
        command_button(app, ui, Command::ZoomFit);
        command_button(app, ui, Command::ZoomOneToOne);
        command_button(app, ui, Command::ShowHelp);
    });
}
