<?xml version="1.0" encoding="utf-8"?>
<!--
  arlight: a NativeActivity app (no Java or Kotlin code: android:hasCode="false"); its native code
  is lib/arm64-v8a/libmain.so, the `arlight-android` crate's cdylib (lib name "main").

  minSdkVersion 28: Android 9 is the first release whose Vulkan loader supports Vulkan 1.1, which
  the renderer needs (classic render passes, nothing newer). The uses-feature below keeps the app
  off devices whose driver is older. Everything else it calls is older: Camera2 NDK and
  AImageReader (24), ASensorManager_getInstanceForPackage (26), ATrace (23).
  targetSdkVersion 35: Android 15, what Google Play requires of new apps in 2025.
-->
<manifest xmlns:android="http://schemas.android.com/apk/res/android"
    package="org.arlight"
    android:versionCode="1"
    android:versionName="0.1.0">

    <uses-sdk android:minSdkVersion="28" android:targetSdkVersion="35" />

    <uses-permission android:name="android.permission.CAMERA" />

    <!-- Vulkan 1.1.0 = (1 << 22) | (1 << 12) = 0x401000. -->
    <uses-feature android:name="android.hardware.vulkan.version"
        android:version="0x401000" android:required="true" />
    <uses-feature android:name="android.hardware.camera" android:required="true" />
    <uses-feature android:name="android.hardware.sensor.accelerometer" android:required="true" />
    <uses-feature android:name="android.hardware.sensor.gyroscope" android:required="false" />

    <!-- Native libraries stay uncompressed in the APK (page-aligned by zipalign -P 16) and are
         mapped from it, not extracted. -->
    <application
        android:label="arlight"
        android:hasCode="false"
        android:extractNativeLibs="false">

        <!-- Lets Perfetto and simpleperf profile release builds too (API 29+; ignored by 28). -->
        <profileable android:shell="true" />

        <!-- configChanges: rotation and resizing arrive as events (the swapchain is recreated
             with the new pre-rotation) instead of restarting the activity. fullUser: all four
             rotations, unless the user locked rotation. -->
        <activity
            android:name="android.app.NativeActivity"
            android:exported="true"
            android:configChanges="orientation|screenSize|screenLayout|smallestScreenSize|keyboardHidden|uiMode|density"
            android:screenOrientation="fullUser"
            android:theme="@android:style/Theme.NoTitleBar.Fullscreen">
            <meta-data android:name="android.app.lib_name" android:value="main" />
            <intent-filter>
                <action android:name="android.intent.action.MAIN" />
                <category android:name="android.intent.category.LAUNCHER" />
            </intent-filter>
        </activity>
    </application>
</manifest>
