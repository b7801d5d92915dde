"""Tremor networks: the eight forecasting networks of the thesis's appendix A in torch with
Keras semantics, their training (section 2.4.1, with the derivative constraint losses of
eq. 2.9-2.11), safe checkpoints, and a forecaster for the predictor's ``forecast(history)``
contract (section 3.3: Seq CNN-LSTM 1 at 200 Hz, 1 s in, 20 samples out).

API::

    from tremor_networks import ARCHITECTURES, NetworkSettings, TrainSettings

    from tremor_networks.architectures import build_network, parameter_counts
    model = build_network(NetworkSettings("seq_cnn_lstm1"), input_samples=1000, n_inputs=3, horizon=100)

    from tremor_networks.training import predict, train_network
    result = train_network(dataset, NetworkSettings("seq_cnn_lstm1"), TrainSettings(seed=0))  # a TremorDataset
    result.model, result.history, result.best_epoch, result.checkpoint.metrics["test"]  # RMSE, R^2, Pearson r
    predict(result.model, dataset.split("test").inputs)          # (n_windows, horizon), scaled 0..1

    from tremor_networks.evaluation import evaluate_checkpoint   # a checkpoint on another record

    from tremor_networks.checkpoint import load_checkpoint, save_checkpoint
    save_checkpoint("model.pt", result.checkpoint);  checkpoint = load_checkpoint("model.pt")

    from tremor_networks.forecaster import NetworkForecast
    backend = NetworkForecast("model.pt", sample_time=0.005, horizon=20)  # refuses another rate/horizon
    backend.forecast(history)          # history: predictor_fmu.predictor.TremorHistory -> (20, 2)
    NetworkForecast("model.pt", 0.005, 20, engine="onnxruntime")   # default engine: compiled

The chapter-2 tables (Tables 2.1-2.5, EMG ablation, BMFLC baseline) are thesis studies of
the application: ``tremorsim.nn_studies``.

Modules: ``settings`` (the dataclasses, torch-free), ``architectures``, ``losses``,
``metrics`` (RMSE, R^2, Pearson r; numpy only), ``training``, ``checkpoint``,
``evaluation``, ``inference`` (the fast batch-1 paths: ONNX Runtime, TorchScript and the
compiled kernel, ``compiled``),
``forecaster``, ``commands`` (``tremorsim nn ...``). torch and ONNX Runtime are imported only by the
functions that need them, never by this package or the command line at start-up.
"""
from tremor_networks.settings import ARCHITECTURES, DISPLAY_NAMES, NetworkSettings, TrainSettings

__all__ = ["ARCHITECTURES", "DISPLAY_NAMES", "NetworkSettings", "TrainSettings"]
