"""The local web app (``rig2wave ui``, the ``[ui]`` extra): drawing -> mask/joints/hair/SDI fixes ->
motion -> animation, in one page. :mod:`rig2wave.ui.workflow` and :mod:`rig2wave.ui.sessions` use no
web library; :mod:`rig2wave.ui.app` (starlette + uvicorn) serves them. The core never imports this
package."""
