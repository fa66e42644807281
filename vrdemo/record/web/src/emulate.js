// The page with Meta's WebXR emulation runtime (iwer) in place of a headset: an emulated
// Quest 3 whose hands (or controllers) tests and desktop users drive from JavaScript.
import { XRDevice, metaQuest3 } from 'iwer';
import { start } from './app.js';

const params = new URLSearchParams(location.search);
const device = new XRDevice(metaQuest3);
// Without forceInstall a browser's native navigator.xr wins and asks for a user gesture.
device.installRuntime({ forceInstall: true });
device.primaryInputMode = params.get('input') === 'controller' ? 'controller' : 'hand';
window.vrdemoEmulator = device;
start({ emulated: true });
