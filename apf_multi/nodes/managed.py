"""Managed (lifecycle) nodes, as Nav2's: a node that can run under a lifecycle manager.

A node class mixes in :class:`Managed` (before ``Node``) and declares the read-only
parameter ``managed`` (:data:`MANAGED_PARAM`, default false) before calling
:meth:`Managed._init_managed`:

* ``managed:=false`` (the default, what ``ros2 run apf_multi supervisor`` gives): a plain
  node. It configures and activates itself while it is built; there are no lifecycle
  services, and a bad configuration raises from the constructor (the executable prints it
  and exits 2), as before.
* ``managed:=true`` (``ros2 run apf_multi supervisor --ros-args -p managed:=true``, or a
  launch file's ``parameters=[{'managed': True}]``): a lifecycle node
  (``rclpy.lifecycle``) with the standard services ``~/change_state``, ``~/get_state``,
  ``~/get_available_states``, ``~/get_available_transitions``, ``~/get_transition_graph`` and
  the ``~/transition_event`` topic, so ``ros2 lifecycle set /supervisor configure`` or Nav2's
  ``lifecycle_manager`` (``node_names: [supervisor]``, ``autostart: true``) drive it. It
  starts ``unconfigured`` with no topics.

The transitions call the node's hooks:

* configure -> :meth:`Managed.on_configure_node`: read the configuration, create
  subscriptions and publishers. An exception fails the transition (``unconfigured``) and is
  logged with its reason.
* activate -> :meth:`Managed.on_activate_node`: from now on the node commands its robot.
* deactivate -> :meth:`Managed.on_deactivate_node`: the node sends its robot a zero command
  once; while ``inactive`` every command it would send is a zero (:attr:`Managed.active`).
* cleanup -> :meth:`Managed.on_cleanup_node`: destroy what configure made.
* shutdown (from any primary state) -> deactivate's zero if it was active, then cleanup.
"""

from __future__ import annotations

from typing import Any

from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

MANAGED_PARAM = "managed"
MANAGED_DESCRIPTION = ("run as a lifecycle (managed) node, as Nav2's: start unconfigured, "
                       "configure/activate through ~/change_state; inactive = zero command "
                       "(false: a plain node, active at once)")


class ConfigureError(Exception):
    """Raised by :meth:`Managed._init_managed` for a plain node whose configure failed."""


class Managed(LifecycleNodeMixin):
    """Lifecycle support for a ``Node`` subclass (mix in before ``Node``; call ``Node.__init__``
    yourself, then :meth:`_init_managed`)."""

    managed: bool = False
    _configure_error: BaseException | None = None

    def _init_managed(self, managed: bool) -> None:
        """Set up the state machine (services only when ``managed``); a plain node is
        configured and activated here, re-raising what its configure raised."""
        self.managed = bool(managed)
        LifecycleNodeMixin.__init__(self, enable_communication_interface=self.managed)
        if self.managed:
            self.get_logger().info("managed node: unconfigured; configure and activate it "
                                   "through its lifecycle services")
            return
        self._configure_error = None
        self.trigger_configure()
        if self._configure_error is not None:
            error, self._configure_error = self._configure_error, None
            raise error
        self.trigger_activate()

    # -- state ----------------------------------------------------------------------------

    @property
    def lifecycle_state(self) -> str:
        """``unconfigured`` | ``inactive`` | ``active`` | ``finalized`` (or a transition)."""
        return str(self._state_machine.current_state[1])

    @property
    def active(self) -> bool:
        """Is the node allowed to command its robot?"""
        return self.lifecycle_state == "active"

    # -- hooks the node implements --------------------------------------------------------

    def on_configure_node(self) -> None:
        """Create subscriptions and publishers (raise to refuse the configuration)."""

    def on_activate_node(self) -> None:
        """Start commanding."""

    def on_deactivate_node(self) -> None:
        """Send a zero command (the node is about to be inactive)."""

    def on_cleanup_node(self) -> None:
        """Destroy what :meth:`on_configure_node` created."""

    # -- rclpy.lifecycle callbacks ---------------------------------------------------------

    def _run(self, what: str, hook: Any) -> TransitionCallbackReturn:
        try:
            hook()
        except Exception as exc:  # rclpy would turn it into ERROR without a word
            if not self.managed and what == "configure":
                self._configure_error = exc
            else:
                self.get_logger().error(f"{what} failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        if self.managed:
            self.get_logger().info(f"{what}: done")
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._run("configure", self.on_configure_node)
        if result != TransitionCallbackReturn.SUCCESS:
            self._run("cleanup after a failed configure", self.on_cleanup_node)
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("activate", self.on_activate_node)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("deactivate", self.on_deactivate_node)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("cleanup", self.on_cleanup_node)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if state.label == "active":
            self._run("shutdown: stop", self.on_deactivate_node)
        if state.label in ("active", "inactive"):
            return self._run("shutdown: cleanup", self.on_cleanup_node)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f"error while leaving {state.label}: cleaning up")
        self._run("error cleanup", self.on_cleanup_node)
        return TransitionCallbackReturn.SUCCESS
