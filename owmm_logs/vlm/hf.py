"""Local Hugging Face transformers checkpoints (image-text-to-text), greedy decoding.

For replaying a fine-tuned checkpoint without a server (e.g. in CI on a small model,
or on a workstation GPU). torch and transformers are an optional extra
(``pip install owmm-logs[hf]``) and are imported only when such a model is loaded, so
the rest of the toolkit never pays for them.

The prompt becomes one user message of interleaved text and image items, rendered with
the checkpoint's chat template when it has one; the images are PIL images decoded from
the exact logged bytes. Decoding is greedy (``do_sample=False``) so a replay is
repeatable.

The processor is loaded with ``AutoProcessor``; if that fails (typically a processor
that also wants a video processor, which needs torchvision: InternVL — the paper's
family, through transformers' native InternVL classes — and Qwen2.5-VL), it is rebuilt
from its image processor and tokenizer alone, as a subclass of its own class that has
no video part (`without_video`) — the agent never sends video. No public transformers
API builds such a processor without a video processor object (every part its
``__init__`` names must be given, and of its class), so that subclass rewrites the
class's signature; it is proven only on the transformers releases in
`VIDEOLESS_PROVEN_ON` (tests/test_vlm_hf_families.py) and refuses others in one line.
"""

from __future__ import annotations

import importlib
import io
import json
import threading
import time
from pathlib import Path
from typing import Any, Protocol

from owmm_logs.agent.types import Prompt
from owmm_logs.errors import ModelError, ModelSpecError
from owmm_logs.vlm.base import ModelAnswer, ModelRequest

DEFAULT_MAX_NEW_TOKENS = 1024


def _require(module: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ModelSpecError(f"hf models need the optional extra: pip install 'owmm-logs[hf]' "
                             f"(cannot import {module}: {exc})") from None


VIDEOLESS_PROVEN_ON = ("5.27",)
"""The transformers releases (major.minor) `without_video` is proven on: it relies on how
transformers reads a processor's parts and settings from its ``__init__`` signature."""


class ProcessorClass(Protocol):
    """A transformers processor class, as `without_video` uses it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None: ...


def check_videoless_proven(version: str) -> None:
    """Nothing when `version` (transformers') is a release `without_video` is proven on;
    else a one-line `ModelSpecError` saying what to do."""
    release = ".".join(version.split(".")[:2])
    if release not in VIDEOLESS_PROVEN_ON:
        raise ModelSpecError(f"hf: this processor needs torchvision, or a transformers release its no-video "
                             f"build is proven on ({', '.join(VIDEOLESS_PROVEN_ON)}), not {version}: "
                             f"pip install torchvision")


def without_video(cls: type[ProcessorClass]) -> type[ProcessorClass]:
    """`cls` (a transformers processor class) with no video processor among its parts.

    Without torchvision, transformers cannot even check a video processor argument — a
    ``None`` one included — so a processor class that lists one (InternVL, Qwen2.5-VL)
    cannot be built. The subclass's ``__init__`` does not name it, so the processor's
    parts are the image processor and the tokenizer alone; the agent never sends video.
    Such a class is built only on a transformers release in `VIDEOLESS_PROVEN_ON`."""
    import inspect
    own = inspect.signature(cls.__init__)
    if "video_processor" not in own.parameters:
        return cls
    check_videoless_proven(str(_require("transformers").__version__))

    def __init__(self: Any, image_processor: Any = None, tokenizer: Any = None, chat_template: Any = None,
                 **kwargs: Any) -> None:
        cls.__init__(self, image_processor=image_processor, tokenizer=tokenizer, video_processor=None,
                     chat_template=chat_template, **kwargs)

    # Its signature is the class's own less the video part: transformers reads a processor's
    # parts and its saved settings (e.g. InternVL's image_seq_length) from that signature.
    __init__.__signature__ = own.replace(  # type: ignore[attr-defined]  # inspect.signature reads this attribute; functions do not declare it
        parameters=[p for n, p in own.parameters.items() if n != "video_processor"])
    return type(cls.__name__, (cls,), {"__init__": __init__, "__module__": cls.__module__,
                                       "__doc__": cls.__doc__})


def _processor_from_pieces(path: str) -> Any:
    """Build the checkpoint's processor class from its image processor and tokenizer
    only (no video processor), for environments without torchvision."""
    transformers = _require("transformers")
    config_path = Path(path) / "processor_config.json"
    config: dict[str, Any] = {}
    if config_path.is_file():
        config = json.loads(config_path.read_text(encoding="utf-8"))
    image_processor = transformers.AutoImageProcessor.from_pretrained(path)
    tokenizer = transformers.AutoTokenizer.from_pretrained(path)
    template_path = Path(path) / "chat_template.jinja"
    chat_template = (template_path.read_text(encoding="utf-8") if template_path.is_file()
                     else config.get("chat_template") or getattr(tokenizer, "chat_template", None))
    cls_name = config.get("processor_class")
    cls = getattr(transformers, cls_name, None) if isinstance(cls_name, str) else None
    if cls is None:
        raise ModelError(f"hf: {path}: processor_config.json names no known processor_class")
    import inspect
    accepted = set(inspect.signature(cls.__init__).parameters)
    kwargs = {k: v for k, v in config.items()
              if k in accepted and not isinstance(v, dict)
              and k not in ("processor_class", "chat_template", "image_processor", "tokenizer", "video_processor")}
    return without_video(cls)(image_processor=image_processor, tokenizer=tokenizer, chat_template=chat_template,
                              **kwargs)


def _load_processor(path: str) -> Any:
    transformers = _require("transformers")
    try:
        return transformers.AutoProcessor.from_pretrained(path)
    except Exception as first:   # noqa: BLE001 - any failure: try the pieces, report both
        try:
            return _processor_from_pieces(path)
        except ModelSpecError:        # this transformers cannot build it without video: say only that
            raise
        except Exception as second:   # noqa: BLE001 - any failure: report it with the first
            raise ModelError(f"hf: cannot load a processor from {path}: {type(first).__name__}: "
                             f"{' '.join(str(first).split())[:200]}; from its pieces: "
                             f"{type(second).__name__}: {' '.join(str(second).split())[:200]}") from None


def _usable_device(torch: Any, device: str) -> str:
    """`device` when this machine has it; else a `ModelSpecError` saying so, before any weight
    is read (a CUDA device asked of a CPU build would fail deep inside torch)."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError) as exc:
        raise ModelSpecError(f"hf: unknown device {device!r} ({' '.join(str(exc).split())[:120]})") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
            raise ModelSpecError(f"hf: device {device!r} is not available on this machine "
                                 f"(torch {torch.__version__}, {build}, no CUDA device); use device=cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ModelSpecError(f"hf: device {device!r} does not exist "
                                 f"({torch.cuda.device_count()} CUDA device(s))")
    elif dev.type == "mps" and not torch.backends.mps.is_available():
        raise ModelSpecError(f"hf: device {device!r} is not available on this machine; use device=cpu")
    return device


class HFModel:
    """`Model` running a local transformers image-text-to-text checkpoint.

    `path` is a directory saved by ``save_pretrained`` (model + processor). `device`
    defaults to CUDA when available, else CPU; `dtype` is a torch dtype name
    ("float16", "bfloat16", …) or None for the checkpoint's own. `name` overrides the
    model id's name (default: the directory name).
    """

    box_format: str | None = None     # how its answers' boxes are parsed (`load_model`'s option; None: the input's)

    def __init__(self, path: str, *, max_new_tokens: int = DEFAULT_MAX_NEW_TOKENS,
                 device: str | None = None, dtype: str | None = None, name: str | None = None) -> None:
        if max_new_tokens < 1:
            raise ModelSpecError(f"hf: max_new_tokens must be ≥ 1, not {max_new_tokens}")
        directory = Path(path)
        if not directory.is_dir():
            raise ModelSpecError(f"hf: {path} is not a checkpoint directory")
        if not (directory / "config.json").is_file():
            raise ModelSpecError(f"hf: {path} has no config.json (not a saved transformers checkpoint)")
        torch = _require("torch")
        transformers = _require("transformers")
        _require("PIL.Image")
        self.path = str(directory)
        self._name = name or f"{directory.resolve().name}@{_checkpoint_digest(directory)}"
        self._max_new_tokens = int(max_new_tokens)
        self._device = _usable_device(torch, device) if device else ("cuda" if torch.cuda.is_available() else "cpu")
        load_kwargs: dict[str, Any] = {}
        if dtype is not None:
            torch_dtype = getattr(torch, dtype, None)
            if not isinstance(torch_dtype, torch.dtype):
                raise ModelSpecError(f"hf: unknown dtype {dtype!r}")
            major = int(str(transformers.__version__).split(".")[0])
            load_kwargs["dtype" if major >= 5 else "torch_dtype"] = torch_dtype
        self._processor = _load_processor(self.path)
        try:
            model = transformers.AutoModelForImageTextToText.from_pretrained(self.path, **load_kwargs)
        except Exception as exc:   # noqa: BLE001 - transformers raises many kinds
            raise ModelError(f"hf: cannot load an image-text-to-text model from {self.path}: "
                             f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}") from None
        self._model = model.to(self._device).eval()
        self._torch = torch
        self._lock = threading.Lock()   # one generate at a time: a model is not re-entrant

    # --- Model protocol ------------------------------------------------------
    @property
    def model_id(self) -> str:
        return f"hf:{self._name}"

    @property
    def decoding(self) -> dict[str, Any]:
        return {"do_sample": False, "max_new_tokens": self._max_new_tokens}

    def answer(self, request: ModelRequest) -> ModelAnswer:
        if self._model is None:
            raise ModelError(f"hf: model is closed (step {request.step_id})")
        images = self._images(request.prompt, request.step_id)
        text = self._chat_text(request.prompt)
        try:
            inputs = self._processor(text=text, images=images or None, return_tensors="pt")
        except Exception as exc:   # noqa: BLE001 - processors raise many kinds; the step fails, not the run
            raise ModelError(f"hf: step {request.step_id}: processor failed: {type(exc).__name__}: "
                             f"{' '.join(str(exc).split())[:300]}") from None
        inputs = inputs.to(self._device)
        tokenizer = getattr(self._processor, "tokenizer", self._processor)
        pad = getattr(tokenizer, "pad_token_id", None)
        if pad is None:
            pad = getattr(tokenizer, "eos_token_id", None)
        with self._lock, self._torch.inference_mode():
            t0 = time.perf_counter()
            try:
                out = self._model.generate(**inputs, do_sample=False, max_new_tokens=self._max_new_tokens,
                                           pad_token_id=pad)
            except Exception as exc:   # noqa: BLE001 - torch and transformers raise many kinds; the step fails
                raise ModelError(f"hf: step {request.step_id}: generation failed: {type(exc).__name__}: "
                                 f"{' '.join(str(exc).split())[:300]}") from None
            latency = time.perf_counter() - t0
        n_in = int(inputs["input_ids"].shape[1])
        new = out[0, n_in:]
        answer = tokenizer.decode(new, skip_special_tokens=True)
        eos = getattr(tokenizer, "eos_token_id", None)
        # as a server reports it: "length" when generation stopped at max_new_tokens, not at EOS
        cut = int(new.shape[0]) >= self._max_new_tokens and (eos is None or int(new[-1]) != eos)
        return ModelAnswer(text=answer, model_id=self.model_id, latency_s=latency,
                           prompt_tokens=n_in, completion_tokens=int(new.shape[0]),
                           extra={"layout": "interleaved", "finish_reason": "length" if cut else "stop"})

    def close(self) -> None:
        self._model = None
        self._processor = None

    def __repr__(self) -> str:
        return f"HFModel({self.path!r}, device={self._device!r}, max_new_tokens={self._max_new_tokens})"

    # --- internals -----------------------------------------------------------
    def _images(self, prompt: Prompt, step_id: str) -> list[Any]:
        from PIL import Image
        out = []
        for img in prompt.images:
            try:
                with Image.open(io.BytesIO(img.data)) as pil:
                    out.append(pil.convert("RGB"))
            except Exception as exc:   # noqa: BLE001 - PIL raises several kinds
                raise ModelError(f"hf: step {step_id}: image {img.index} does not decode: {exc}") from None
        return out

    def _chat_text(self, prompt: Prompt) -> str:
        """The prompt as the model's input text, images as the processor's image token."""
        template = getattr(self._processor, "chat_template", None)
        if template:
            content: list[dict[str, Any]] = [
                {"type": "text", "text": p["text"]} if p["type"] == "text" else {"type": "image"}
                for p in prompt.parts]
            text: str = self._processor.apply_chat_template([{"role": "user", "content": content}],
                                                            add_generation_prompt=True, tokenize=False)
            return text
        token = getattr(self._processor, "image_token", None) or "<image>"
        return "".join(p["text"] if p["type"] == "text" else token for p in prompt.parts)


def _checkpoint_digest(directory: Path) -> str:
    """8 hex digits naming a checkpoint by its config and its weight files' names and
    sizes (cheap, copy-proof): two folders both called `final` get different model ids,
    and so different cassette keys."""
    import hashlib
    h = hashlib.sha256((directory / "config.json").read_bytes())
    for f in sorted(directory.iterdir()):
        if f.suffix in (".safetensors", ".bin", ".pt", ".json") and f.is_file():
            h.update(f"{f.name}:{f.stat().st_size}\n".encode())
    return h.hexdigest()[:8]
