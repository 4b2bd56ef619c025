"""JupyterLab for the lessons (``bash scripts/lab.sh``): a notebook opens unmodified.

JupyterLab writes the running kernel's ``language_info`` (name, Python version, lexer, ...) into a
notebook's metadata as soon as the notebook opens, and a notebook whose stored ``language_info``
differs from it shows as modified before the student has typed anything (the tab's dot, a
"save changes?" prompt on close). The lessons are committed with ``language_info: {name: python}``
only, since the exact Python version is the student's, not the repository's. The contents manager
here, which ``scripts/lab.sh`` starts JupyterLab with, fills in the ``language_info`` of the
``python3`` kernel (ipykernel on the interpreter running the server, the one the lessons' kernelspec
names) when a notebook is read, so what the kernel reports matches what was loaded. Files on disk
are not touched; jupytext's pairing wraps this manager as it wraps the default one.
"""

from __future__ import annotations

from jupyter_server.services.contents.largefilemanager import AsyncLargeFileManager

__all__ = ["LessonContentsManager", "kernel_language_info"]

#: The kernel whose ``language_info`` is filled in: the lessons' kernelspec.
KERNEL_NAME = "python3"


def kernel_language_info() -> dict:
    """The ``language_info`` an ipykernel on this interpreter reports in its ``kernel_info`` reply.

    Returns
    -------
    dict
        A copy of ``ipykernel.ipkernel.IPythonKernel.language_info`` (the Python version included).
    """
    from ipykernel.ipkernel import IPythonKernel

    info = IPythonKernel.language_info
    return {key: dict(value) if isinstance(value, dict) else value for key, value in info.items()}


class LessonContentsManager(AsyncLargeFileManager):
    """Jupyter Server's default contents manager, with a read notebook's ``language_info`` completed.

    For a notebook whose kernelspec is :data:`KERNEL_NAME` and whose ``language_info`` names Python,
    :meth:`get` returns the metadata with the ``language_info`` of :func:`kernel_language_info`.
    """

    async def get(self, path, content=True, type=None, format=None, **kwargs):  # noqa: A002 - the API's names
        """The model of ``path`` (see ``jupyter_server.services.contents.manager.ContentsManager.get``).

        Parameters
        ----------
        path : str
            API path of the file or directory, relative to the server's root.
        content : bool, optional
            Whether to include the contents.
        type : {"file", "directory", "notebook"}, optional
            The type of the model.
        format : {"text", "base64", "json"}, optional
            The format of a file's contents.
        **kwargs
            Passed on to the parent (``require_hash`` in recent servers).

        Returns
        -------
        dict
            The model; for a lesson notebook its ``content.metadata.language_info`` is the kernel's.
        """
        model = await super().get(path, content=content, type=type, format=format, **kwargs)
        if model.get("type") == "notebook" and model.get("content") is not None:
            metadata = model["content"].setdefault("metadata", {})
            kernelspec = metadata.get("kernelspec") or {}
            language = (metadata.get("language_info") or {}).get("name", "python")
            if kernelspec.get("name") == KERNEL_NAME and language == "python":
                metadata["language_info"] = kernel_language_info()
        return model
