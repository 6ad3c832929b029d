"""Agentic data synthesis: expert episode logs → InternVL instruction-tuning data (`owmm export-sft`).

The paper's second contribution: key steps of recorded expert episodes become chat
samples — the exact prompt the model saw (8 scene frames and the head-camera view as
``<image>`` placeholders, task, history) and the ground truth written as the paper's
JSON answer — with every image stored once, by digest, as the logged bytes. Modules,
one job each:

* `select`  — key-step selection and filters (the rules, documented there);
* `extract` — one logged step → a candidate sample and the facts selection needs;
* `dataset_writer`  — the dataset folder, streamed;   * `layout` — its files;
* `logs_to_dataset` — the run over many logs;         * `stats`  — counts per action / reason;
* `dataset` — reading a dataset back (`iter_dataset_steps`), and its episodes as logs
  for `owmm replay --dataset`.

    from replayers.sft import ExportOptions, export_sft, iter_dataset_steps
    export_sft(["logs/"], ExportOptions(output=Path("sft/train"), split="train"))
    for sample in iter_dataset_steps("sft/train"):
        sample.prompt, sample.ground_truth
"""

from replayers.sft.dataset import (
           DatasetEpisode,
           DatasetSample,
           dataset_episodes,
           iter_dataset_steps,
)
from replayers.sft.dataset_files import DatasetError
from replayers.sft.logs_to_dataset import (
           ExportError,
           ExportOptions,
           ExportResult,
           export_sft,
)
from replayers.sft.select import REASONS, Rules

__all__ = ["DatasetEpisode", "DatasetError", "DatasetSample", "ExportError", "ExportOptions", "ExportResult",
           "REASONS", "Rules", "dataset_episodes", "export_sft", "iter_dataset_steps"]
